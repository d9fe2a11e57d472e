//! Who may open the console's WebSocket, and who of them drives.
//!
//! A browser lets any page it shows open a WebSocket to any address, the operator's
//! `127.0.0.1` included, and sends the page's origin along; it does not let the page read or
//! set other headers than the subprotocol list. So the upgrade of `/ws` is refused unless:
//! - the `Origin` header, when there is one, is the console's own (`{scheme}://{Host}`, and over
//!   plain HTTP the `Host` is an IP literal or `localhost`, so a page that re-binds its own DNS
//!   name to the gateway's address is not "the console's origin"): else **403**;
//! - the client offers the operator token as a subprotocol (`mate-token.<token>`, beside the
//!   protocol name [`PROTOCOL`]), compared in constant time: else **401**;
//! - fewer than [`MAX_CLIENTS`] clients are connected: else **503**.
//!
//! Of the clients let in, the first drives ([`Roles`]); the others see the status and the
//! camera and have their input and episode controls refused and counted. The role frees when
//! its client disconnects; a viewer may then take it.
//!
//! Why a subprotocol and not the first message: the token is checked before the socket
//! exists, so a page without it gets an HTTP error and never a socket that streams the robot's
//! state, and the server never holds unauthenticated sockets. Decision 0028 says more.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};

/// The subprotocol the console speaks; the server selects it, so a browser accepts the socket.
pub const PROTOCOL: &str = "mate-console.v1";

/// The prefix of the subprotocol that carries the operator token.
pub const TOKEN_PROTOCOL_PREFIX: &str = "mate-token.";

/// Clients connected at once, the driver included; more are refused (503).
pub const MAX_CLIENTS: usize = 8;

/// Bytes of OS randomness in a generated token (128 bits).
const TOKEN_BYTES: usize = 16;

/// Shortest and longest token a file may hold.
const TOKEN_LEN: std::ops::RangeInclusive<usize> = 16..=256;

/// Why a token could not be had.
#[derive(Debug, thiserror::Error)]
pub enum TokenError {
    /// The OS random number generator failed.
    #[error("the OS random number generator failed: {0}")]
    Random(getrandom::Error),
    /// The token file could not be read.
    #[error("cannot read the console token file {path}")]
    Read {
        /// The file.
        path: PathBuf,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The token file's content is no usable token.
    #[error(
        "the console token in {path} must be 16 to 256 characters of A-Z a-z 0-9 . _ ~ - (it rides in a WebSocket subprotocol and a URL fragment)"
    )]
    Invalid {
        /// The file.
        path: PathBuf,
    },
}

/// The operator token: a shared secret the browser presents to open the console's socket.
#[derive(Clone, PartialEq, Eq)]
pub struct OperatorToken {
    secret: String,
    generated: bool,
}

impl std::fmt::Debug for OperatorToken {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OperatorToken")
            .field("secret", &"<redacted>")
            .field("generated", &self.generated)
            .finish()
    }
}

impl OperatorToken {
    /// A fresh token of 128 bits from the OS RNG, as 32 hex digits.
    pub fn random() -> Result<Self, TokenError> {
        let mut bytes = [0u8; TOKEN_BYTES];
        getrandom::fill(&mut bytes).map_err(TokenError::Random)?;
        let secret = bytes.iter().map(|b| format!("{b:02x}")).collect();
        Ok(Self {
            secret,
            generated: true,
        })
    }

    /// The token in `path` (surrounding whitespace ignored).
    pub fn from_file(path: &Path) -> Result<Self, TokenError> {
        let text = std::fs::read_to_string(path).map_err(|source| TokenError::Read {
            path: path.to_owned(),
            source,
        })?;
        Self::from_secret(text.trim()).ok_or_else(|| TokenError::Invalid {
            path: path.to_owned(),
        })
    }

    /// `secret` as a token, if it is one a subprotocol and a URL fragment carry as is.
    pub fn from_secret(secret: &str) -> Option<Self> {
        let usable = TOKEN_LEN.contains(&secret.len())
            && secret
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b"._~-".contains(&b));
        usable.then(|| Self {
            secret: secret.to_owned(),
            generated: false,
        })
    }

    /// The secret itself, for the URL the operator opens.
    pub fn secret(&self) -> &str {
        &self.secret
    }

    /// Whether this token was generated here (then the start-up URL carries it; a token from
    /// a file is the operator's already and is not printed).
    pub fn generated(&self) -> bool {
        self.generated
    }

    /// Whether `presented` is this token; the time taken does not depend on where they differ.
    pub fn matches(&self, presented: &[u8]) -> bool {
        constant_time_eq(self.secret.as_bytes(), presented)
    }
}

/// `a == b`, reading every byte of both whatever they hold (lengths are not secret: a
/// generated token's is public, and a file's says little).
fn constant_time_eq(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let diff = a
        .iter()
        .zip(b)
        .fold(0u8, |acc, (x, y)| acc | std::hint::black_box(x ^ y));
    std::hint::black_box(diff) == 0
}

/// Why an upgrade was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Refused {
    /// A browser page of another origin (403).
    Origin,
    /// No token, or the wrong one (401).
    Token,
    /// [`MAX_CLIENTS`] are connected (503).
    Full,
}

/// Whether an upgrade with these headers may go ahead: the origin, then the token.
pub fn admit<'a>(
    origin: Option<&[u8]>,
    host: Option<&[u8]>,
    tls: bool,
    protocols: impl IntoIterator<Item = &'a [u8]>,
    token: &OperatorToken,
) -> Result<(), Refused> {
    if let Some(origin) = origin
        && !own_origin(origin, host, tls)
    {
        return Err(Refused::Origin);
    }
    // Every offered protocol is compared, so how many were offered and which one matched
    // does not show in the time taken.
    let mut named = false;
    let mut presented = false;
    for offered in protocols {
        for p in offered.split(|&b| b == b',') {
            let p = p.trim_ascii();
            named |= p == PROTOCOL.as_bytes();
            if let Some(secret) = p.strip_prefix(TOKEN_PROTOCOL_PREFIX.as_bytes()) {
                presented |= token.matches(secret);
            }
        }
    }
    if named && presented {
        Ok(())
    } else {
        Err(Refused::Token)
    }
}

/// Whether `origin` is the console's own: `{scheme}://{host}` for the `Host` the request was
/// sent to, where over plain HTTP that host must be an IP literal or `localhost` (a DNS name
/// could be an attacker's, re-bound to this address; over HTTPS the certificate binds it).
fn own_origin(origin: &[u8], host: Option<&[u8]>, tls: bool) -> bool {
    let Some(host) = host else { return false };
    let scheme: &[u8] = if tls { b"https://" } else { b"http://" };
    let Some(rest) = origin.strip_prefix(scheme) else {
        return false;
    };
    if !rest.eq_ignore_ascii_case(host) {
        return false;
    }
    tls || host_is_literal(host)
}

/// Whether a `Host` header names an IP address or `localhost` (with or without a port).
fn host_is_literal(host: &[u8]) -> bool {
    let Ok(host) = std::str::from_utf8(host) else {
        return false;
    };
    let name = if let Some(v6) = host.strip_prefix('[') {
        match v6.split_once(']') {
            Some((ip, "")) => ip,
            Some((ip, port)) if port.strip_prefix(':').is_some_and(is_port) => ip,
            _ => return false,
        }
    } else {
        match host.rsplit_once(':') {
            Some((name, port)) if is_port(port) => name,
            Some(_) => return false,
            None => host,
        }
    };
    name.eq_ignore_ascii_case("localhost") || name.parse::<std::net::IpAddr>().is_ok()
}

fn is_port(s: &str) -> bool {
    !s.is_empty() && s.len() <= 5 && s.bytes().all(|b| b.is_ascii_digit())
}

/// What the console refused, by reason; shown in its status message.
#[derive(Debug, Default)]
pub struct Counters {
    /// Upgrades from a page of another origin.
    pub origin: AtomicU64,
    /// Upgrades without the token or with a wrong one.
    pub token: AtomicU64,
    /// Upgrades while [`MAX_CLIENTS`] were connected.
    pub full: AtomicU64,
    /// Messages that did not parse or were out of bounds ([`super::message::parse`]).
    pub malformed: AtomicU64,
    /// Input and controls from a view-only client.
    pub view_only: AtomicU64,
}

impl Counters {
    /// Counts one refusal of an upgrade.
    pub fn refused(&self, why: Refused) {
        let counter = match why {
            Refused::Origin => &self.origin,
            Refused::Token => &self.token,
            Refused::Full => &self.full,
        };
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// The counts as the status message carries them.
    pub fn to_json(&self) -> serde_json::Value {
        let n = |c: &AtomicU64| c.load(Ordering::Relaxed);
        serde_json::json!({
            "origin": n(&self.origin),
            "token": n(&self.token),
            "full": n(&self.full),
            "malformed": n(&self.malformed),
            "view_only": n(&self.view_only),
        })
    }
}

/// A connected client's role.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    /// Its input drives the robot and it controls episodes.
    Driver,
    /// It sees; its input and controls are refused.
    Viewer,
}

impl Role {
    /// The role's name on the wire.
    pub fn name(self) -> &'static str {
        match self {
            Role::Driver => "driver",
            Role::Viewer => "viewer",
        }
    }
}

#[derive(Debug, Default)]
struct Seats {
    next_id: u64,
    clients: usize,
    driver: Option<u64>,
}

/// The connected clients and which of them drives.
#[derive(Debug, Default)]
pub struct Roles {
    seats: Mutex<Seats>,
}

/// A connected client; dropping it disconnects it (and frees the driver role it held).
#[derive(Debug)]
pub struct Seat {
    roles: Arc<Roles>,
    id: u64,
}

impl Roles {
    /// Seats a new client: the driver if no one drives, else a viewer; `Err` when full.
    pub fn join(self: &Arc<Self>) -> Result<(Seat, Role), Refused> {
        let mut seats = self.lock();
        if seats.clients >= MAX_CLIENTS {
            return Err(Refused::Full);
        }
        seats.clients += 1;
        seats.next_id += 1;
        let id = seats.next_id;
        let role = if seats.driver.is_none() {
            seats.driver = Some(id);
            Role::Driver
        } else {
            Role::Viewer
        };
        Ok((
            Seat {
                roles: self.clone(),
                id,
            },
            role,
        ))
    }

    /// Connected clients and whether one of them drives.
    pub fn occupancy(&self) -> (usize, bool) {
        let seats = self.lock();
        (seats.clients, seats.driver.is_some())
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Seats> {
        // The critical sections cannot panic; a poisoned lock still holds consistent seats.
        self.seats.lock().unwrap_or_else(|e| e.into_inner())
    }
}

impl Seat {
    /// This client's role now.
    pub fn role(&self) -> Role {
        if self.roles.lock().driver == Some(self.id) {
            Role::Driver
        } else {
            Role::Viewer
        }
    }

    /// Takes the driver role if it is free; the role this client has afterwards.
    pub fn take(&self) -> Role {
        let mut seats = self.roles.lock();
        if seats.driver.is_none() {
            seats.driver = Some(self.id);
        }
        if seats.driver == Some(self.id) {
            Role::Driver
        } else {
            Role::Viewer
        }
    }
}

impl Drop for Seat {
    fn drop(&mut self) {
        let mut seats = self.roles.lock();
        seats.clients -= 1;
        if seats.driver == Some(self.id) {
            seats.driver = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn token() -> OperatorToken {
        OperatorToken::from_secret("0123456789abcdef0123").expect("token")
    }

    fn offer(token: &str) -> String {
        format!("{PROTOCOL}, {TOKEN_PROTOCOL_PREFIX}{token}")
    }

    #[test]
    fn generated_tokens_are_128_bits_and_differ() {
        let (a, b) = (
            OperatorToken::random().expect("rng"),
            OperatorToken::random().expect("rng"),
        );
        assert_eq!(a.secret().len(), 32);
        assert!(a.generated());
        assert_ne!(a, b);
        assert!(OperatorToken::from_secret(a.secret()).is_some());
        assert!(!format!("{a:?}").contains(a.secret()), "Debug hides it");
    }

    #[test]
    fn file_tokens_must_be_long_and_plain() {
        for bad in [
            "short",
            "has space in it......",
            "comma,is,a,separator!!",
            "",
        ] {
            assert!(OperatorToken::from_secret(bad).is_none(), "{bad:?}");
        }
        let dir = std::env::temp_dir().join(format!("mate-token-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let file = dir.join("token");
        std::fs::write(&file, "  s3cret-token_of.the~operator\n").expect("write");
        let t = OperatorToken::from_file(&file).expect("token");
        assert_eq!(t.secret(), "s3cret-token_of.the~operator");
        assert!(!t.generated());
        std::fs::write(&file, "no").expect("write");
        assert!(matches!(
            OperatorToken::from_file(&file),
            Err(TokenError::Invalid { .. })
        ));
        let _ = std::fs::remove_dir_all(dir);
    }

    #[test]
    fn the_token_is_compared_whole() {
        let t = token();
        assert!(t.matches(b"0123456789abcdef0123"));
        assert!(!t.matches(b"0123456789abcdef012"));
        assert!(!t.matches(b"0123456789abcdef01234"));
        assert!(!t.matches(b"1123456789abcdef0123"));
        assert!(!t.matches(b""));
    }

    #[test]
    fn a_page_of_another_origin_is_refused_even_with_the_token() {
        let t = token();
        let good = offer(t.secret());
        let host = Some(&b"127.0.0.1:8080"[..]);
        let ok = |origin: Option<&[u8]>, host: Option<&[u8]>, tls: bool| {
            admit(origin, host, tls, [good.as_bytes()], &t)
        };
        assert_eq!(ok(Some(b"http://127.0.0.1:8080"), host, false), Ok(()));
        assert_eq!(
            ok(Some(b"http://127.0.0.1:9999"), host, false),
            Err(Refused::Origin)
        );
        assert_eq!(
            ok(Some(b"https://127.0.0.1:8080"), host, false),
            Err(Refused::Origin)
        );
        assert_eq!(ok(Some(b"null"), host, false), Err(Refused::Origin));
        assert_eq!(
            ok(Some(b"http://evil.example"), host, false),
            Err(Refused::Origin)
        );
        // DNS re-binding: the page's own name now points here; Origin equals Host, yet over
        // plain HTTP only literal hosts count as the console's.
        let rebound = Some(&b"evil.example:8080"[..]);
        assert_eq!(
            ok(Some(b"http://evil.example:8080"), rebound, false),
            Err(Refused::Origin)
        );
        // Over HTTPS the certificate binds the name.
        assert_eq!(
            ok(Some(b"https://gw.lab:8443"), Some(b"gw.lab:8443"), true),
            Ok(())
        );
        assert_eq!(
            ok(
                Some(b"http://localhost:8080"),
                Some(b"localhost:8080"),
                false
            ),
            Ok(())
        );
        assert_eq!(
            ok(Some(b"http://[::1]:8080"), Some(b"[::1]:8080"), false),
            Ok(())
        );
        assert_eq!(ok(Some(b"http://x"), None, false), Err(Refused::Origin));
    }

    #[test]
    fn without_an_origin_the_token_is_still_needed() {
        let t = token();
        let host = Some(&b"127.0.0.1:8080"[..]);
        let wrong = offer("0123456789abcdef0124");
        assert_eq!(
            admit(None, host, false, [wrong.as_bytes()], &t),
            Err(Refused::Token)
        );
        assert_eq!(
            admit(None, host, false, [PROTOCOL.as_bytes()], &t),
            Err(Refused::Token)
        );
        assert_eq!(admit(None, host, false, [], &t), Err(Refused::Token));
        let bare = format!("{TOKEN_PROTOCOL_PREFIX}{}", t.secret());
        assert_eq!(
            admit(None, host, false, [bare.as_bytes()], &t),
            Err(Refused::Token),
            "the protocol name is needed too"
        );
        let split = [PROTOCOL.as_bytes(), bare.as_bytes()];
        assert_eq!(
            admit(None, host, false, split, &t),
            Ok(()),
            "two header lines"
        );
    }

    #[test]
    fn one_driver_and_the_role_frees_on_disconnect() {
        let roles = Arc::new(Roles::default());
        let (a, ra) = roles.join().expect("a");
        let (b, rb) = roles.join().expect("b");
        assert_eq!((ra, rb), (Role::Driver, Role::Viewer));
        assert_eq!(b.take(), Role::Viewer, "taken");
        assert_eq!(roles.occupancy(), (2, true));
        drop(a);
        assert_eq!(roles.occupancy(), (1, false));
        assert_eq!(b.role(), Role::Viewer, "not handed over unasked");
        assert_eq!(b.take(), Role::Driver);
        let (c, rc) = roles.join().expect("c");
        assert_eq!(rc, Role::Viewer);
        drop((b, c));
        let seats: Vec<_> = (0..MAX_CLIENTS)
            .map(|_| roles.join().expect("seat"))
            .collect();
        assert_eq!(seats[0].1, Role::Driver);
        assert_eq!(roles.join().map(|_| ()), Err(Refused::Full));
    }
}

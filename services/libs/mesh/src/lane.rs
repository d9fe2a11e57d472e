//! Lanes: which link of a multi-link hop between two routers a message rides.
//!
//! A Zenoh transport between two routers may hold several links (`transport/unicast/max_links`);
//! each link declares the priorities it carries (`?prio=A-B` on the connecting endpoint) and a
//! message goes on the link whose range holds its priority most narrowly. The mesh uses four:
//!
//! | lane | priority | carries |
//! |---|---|---|
//! | [`Lane::Bulk`] | 0–7 (all) | everything else: ticks, states, cameras, declarations, events |
//! | [`Lane::Realtime`] | `RealTime` | commands, clock exchanges (and their replies) |
//! | [`Lane::Spare`] | `InteractiveHigh` | the second copy of every command |
//! | [`Lane::Backup`] | `InteractiveLow` | the third copy of every command |
//!
//! Why: every link is TCP (TLS), reliable and ordered, so a segment lost on a long-haul link holds
//! back everything behind it on that link for a retransmission (at least one round trip). On one
//! shared link a lost camera segment delays the commands; on their own thin lane only their own
//! losses do; and a command sent on several lanes is late only when all of them stall at once.
//! A stall lasts a retransmission (~130 ms at 80 ms RTT), so with 0.5 % loss each lane is
//! stalled a few percent of the time: through the Compose WAN two copies left 1–3 % of the
//! commands late, three 0.5–1.5 %. The authority keeps the first copy to arrive and counts the
//! others as duplicates. Where there is one link (a LAN, the embedded mesh) the lanes are
//! priorities in the same link's queues and nothing else changes.
//!
//! Ticks stay on the bulk lane with the states and world states published before them: a tick
//! means "everything of this tick is out", and a higher priority would let it overtake them
//! (lockstep gateways answer a tick from its states). Realtime gateways send on the authority's
//! clock, not when a tick arrives, so a tick held up on the bulk lane holds up no command.

use zenoh::qos::Priority;

/// One lane of a multi-link hop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Lane {
    /// The default lane: any priority without a lane of its own.
    Bulk,
    /// Commands, ticks and clock exchanges: small, on time or useless.
    Realtime,
    /// The second copy of each command.
    Spare,
    /// The third copy of each command.
    Backup,
}

impl Lane {
    /// Every lane, in the order a router connects them.
    pub const ALL: [Lane; 4] = [Lane::Bulk, Lane::Realtime, Lane::Spare, Lane::Backup];

    /// The lanes the copies of a command ride, first copy first.
    pub const COMMAND: [Lane; 3] = [Lane::Realtime, Lane::Spare, Lane::Backup];

    /// The Zenoh priority of the messages on this lane.
    pub fn priority(self) -> Priority {
        match self {
            Lane::Bulk => Priority::DEFAULT,
            Lane::Realtime => Priority::RealTime,
            Lane::Spare => Priority::InteractiveHigh,
            Lane::Backup => Priority::InteractiveLow,
        }
    }

    /// Whether messages on this lane are express (sent at once, not batched with later ones):
    /// every lane but the bulk one.
    pub fn express(self) -> bool {
        self != Lane::Bulk
    }

    /// The endpoint metadata that makes a link this lane (`tls/host:port?{metadata}`).
    pub fn endpoint_metadata(self) -> String {
        match self {
            // Zenoh's own control priority (0) is below the public API's range (1–7).
            Lane::Bulk => "prio=0-7".to_owned(),
            lane => format!("prio={0}-{0}", lane.priority() as u8),
        }
    }

    /// `endpoint` (e.g. `tls/router-core:7447`) as the link of this lane.
    pub fn endpoint(self, endpoint: &str) -> String {
        let metadata = self.endpoint_metadata();
        match endpoint.split_once('#') {
            Some((address, config)) => format!("{address}?{metadata}#{config}"),
            None => format!("{endpoint}?{metadata}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use zenoh::config::EndPoint;

    #[test]
    fn lanes_are_endpoints_zenoh_parses_with_their_priority_ranges() {
        let endpoints: Vec<String> = Lane::ALL
            .iter()
            .map(|l| l.endpoint("tls/router-core:7447"))
            .collect();
        assert_eq!(
            endpoints,
            [
                "tls/router-core:7447?prio=0-7",
                "tls/router-core:7447?prio=1-1",
                "tls/router-core:7447?prio=2-2",
                "tls/router-core:7447?prio=3-3"
            ]
        );
        for e in &endpoints {
            let parsed: EndPoint = e.parse().expect("a valid endpoint");
            assert!(parsed.metadata().get("prio").is_some(), "{e}");
        }
        assert_eq!(
            Lane::Spare.endpoint("tls/h:1#iface=eth0"),
            "tls/h:1?prio=2-2#iface=eth0"
        );
    }

    #[test]
    fn lanes_have_distinct_priorities() {
        let p: Vec<u8> = Lane::ALL.iter().map(|l| l.priority() as u8).collect();
        assert_eq!(p, [5, 1, 2, 3]);
    }
}

//! The operator console end to end in a real browser: headless Chromium opens the console that
//! `mate gateway --console` serves, starts an episode from its buttons, drives robot 0 with key
//! presses (Chrome DevTools Protocol `Input.dispatchKeyEvent`), feeds synthetic XR frames
//! (objects shaped like WebXR's `XRFrame`) through the page's XR input step (pose extraction →
//! WebSocket → gateway → IK), discards the episode, and keeps a
//! screenshot. Checked: the robot's state in the mesh changes (base moves forward under `W`, the
//! left arm moves under the XR reach), a camera frame is drawn, the recording holds what the page
//! asked for, and the episode counter counts the discard. A second test serves the console over
//! HTTPS (a secure context, as WebXR needs) and shows a side-by-side stereo JPEG whole and as
//! its left eye. Each gateway binds port 0 and prints its console URL, the generated operator
//! token in its fragment; the browser opens that URL.

mod common;
mod console_page;

use common::{Procs, endpoint, mcap_files, spawn, spawn_captured, temp_dir};
use console_page::{base64_decode, chromium, console_url, http_get, open_page};
use mate_proto::v1;
use serde_json::json;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_console_drives_the_robot_from_a_real_browser() {
    let Some(chrome) = chromium() else {
        eprintln!(
            "SKIPPED: no Chromium on this machine (`apt-get install chromium`; .ci/run installs it)"
        );
        return;
    };
    let (ep, out) = (endpoint(), temp_dir("console"));
    let out_arg = out.to_str().expect("utf-8").to_owned();
    let mut procs = Procs(Vec::new());
    procs.0.push(spawn(&[
        "authority",
        "--session",
        "console",
        "--listen",
        &ep,
    ]));
    std::thread::sleep(Duration::from_millis(300));
    for args in [
        vec!["recorder", "--out", &out_arg],
        vec!["renderer"],
        vec!["gateway", "--robot", "1"],
    ] {
        let mut full = args.clone();
        full.extend(["--session", "console", "--connect", &ep]);
        procs.0.push(spawn(&full));
    }
    let mut gateway = spawn_captured(&[
        "gateway",
        "--robot",
        "0",
        "--console",
        "127.0.0.1:0",
        "--session",
        "console",
        "--connect",
        &ep,
    ]);
    let console = console_url(&mut gateway, Duration::from_secs(30));
    procs.0.push(gateway);
    assert!(console.token.is_some(), "a generated token is in the URL");
    assert!(
        http_get(console.port, "/").is_some_and(|b| b.contains("MATE operator console")),
        "the console serves its page"
    );

    let (browser, mut cdp) = open_page(&chrome, &out, &console.url, &[]).await;

    // The page is up, connected and showing the mesh's ticks.
    cdp.wait_for(
        "!!(window.mateConsole && mateConsole.connected && mateConsole.lastStatus && mateConsole.role === 'driver')",
        Duration::from_secs(20),
    )
    .await;
    // The token left the address bar at once.
    assert_eq!(cdp.eval("location.hash").await, json!(""));
    // Episode control from the page: ready, then start (realtime, 1500 ticks = 30 s at most).
    cdp.eval("document.getElementById('ticks').value = 1500; document.getElementById('start').click(); true")
        .await;
    cdp.wait_for(
        "mateConsole.lastReply && mateConsole.lastReply.action === 'start' && !mateConsole.lastReply.ok",
        Duration::from_secs(10),
    )
    .await;
    cdp.eval("document.getElementById('ready').click(); true")
        .await;
    cdp.wait_for(
        "mateConsole.lastStatus.ready === true",
        Duration::from_secs(5),
    )
    .await;
    cdp.eval("document.getElementById('start').click(); true")
        .await;
    cdp.wait_for(
        "mateConsole.lastStatus.episode_state === 'running' && mateConsole.lastStatus.tick > 10 && !!mateConsole.lastStatus.base",
        Duration::from_secs(20),
    )
    .await;

    // Keys: hold W for 2 s, the robot walks forward.
    let (x0, y0, yaw0) = cdp.base().await;
    cdp.key("keyDown", "KeyW", "w", 87).await;
    tokio::time::sleep(Duration::from_secs(2)).await;
    cdp.key("keyUp", "KeyW", "w", 87).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    let (x1, y1, _) = cdp.base().await;
    let forward = (x1 - x0) * yaw0.cos() + (y1 - y0) * yaw0.sin();
    assert!(
        forward > 0.3,
        "holding W must walk the robot forward: moved {forward:.3} m"
    );
    cdp.wait_for("mateConsole.framesDrawn > 0", Duration::from_secs(10))
        .await;

    // Synthetic XR feed at 60 Hz through the page's XR input step: objects shaped like WebXR's
    // XRFrame (viewer pose, a left controller with grip space and trigger, a tracked right hand
    // with joint poses), neutral first, then the left controller reaches 15 cm forward and 10 cm
    // up with its trigger pulled while the right hand pinches.
    let left_arm_before = cdp
        .eval("mateConsole.lastStatus.body_rad.slice(15, 22)")
        .await;
    cdp.eval(
        r#"(() => {
        const t = (x, y, z) => ({ transform: { position: { x, y, z }, orientation: { x: 0, y: 0, z: 0, w: 1 } } });
        const frame = (reach) => {
          const joints = { "wrist": t(0.2, 1.2, -0.3), "thumb-tip": t(0.25, 1.25, -0.38),
                           "index-finger-tip": reach ? t(0.25, 1.25, -0.39) : t(0.25, 1.33, -0.42) };
          const left = { handedness: "left", gripSpace: "left-grip",
                         gamepad: { buttons: [{ value: reach ? 1 : 0 }], axes: [0, 0, 0, 0] } };
          const right = { handedness: "right", hand: { get: (name) => name } };
          return {
            session: { inputSources: [left, right] },
            getViewerPose: () => t(0, 1.6, 0),
            getPose: (space) => space === "left-grip" ? (reach ? t(-0.2, 1.3, -0.45) : t(-0.2, 1.2, -0.3)) : null,
            getJointPose: (name) => joints[name] || null,
          };
        };
        let n = 0;
        window.xrFeed = setInterval(() => { mateConsole.injectXrFrame(frame(n++ >= 10)); }, 16);
        return true;
    })()"#,
    )
    .await;
    cdp.wait_for(
        "mateConsole.lastStatus.input_mode === 'xr' && mateConsole.xrFramesSent > 90",
        Duration::from_secs(10),
    )
    .await;
    tokio::time::sleep(Duration::from_secs(1)).await;
    let left_arm_after = cdp
        .eval("mateConsole.lastStatus.body_rad.slice(15, 22)")
        .await;
    let moved: f64 = left_arm_before
        .as_array()
        .expect("joints")
        .iter()
        .zip(left_arm_after.as_array().expect("joints"))
        .map(|(a, b)| (a.as_f64().unwrap_or(0.0) - b.as_f64().unwrap_or(0.0)).abs())
        .fold(0.0, f64::max);
    assert!(
        moved > 0.05,
        "the XR reach must move the robot's left arm (max joint change {moved:.3} rad)"
    );
    cdp.eval("clearInterval(window.xrFeed); true").await;

    // A frame is drawn: the view canvas holds an image that is not one flat colour.
    let drawn = cdp
        .eval(
            r#"(() => { const c = document.getElementById('view');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
            let lo = 255, hi = 0; for (let i = 0; i < d.length; i += 4) { lo = Math.min(lo, d[i]); hi = Math.max(hi, d[i]); }
            return { frames: mateConsole.framesDrawn, format: mateConsole.frameFormat, contrast: hi - lo }; })()"#,
        )
        .await;
    assert!(drawn["contrast"].as_u64().unwrap_or(0) > 20, "{drawn}");
    let shot = cdp
        .call("Page.captureScreenshot", json!({"format": "png"}))
        .await;
    let png = base64_decode(shot["data"].as_str().expect("screenshot"));
    assert!(png.starts_with(b"\x89PNG"), "a PNG screenshot");
    let artifacts = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("console-artifacts");
    std::fs::create_dir_all(&artifacts).expect("artifacts dir");
    let shot_path = artifacts.join("console.png");
    std::fs::write(&shot_path, &png).expect("write screenshot");
    println!(
        "console screenshot: {} ({} bytes; frames drawn {}, format {})",
        shot_path.display(),
        png.len(),
        drawn["frames"],
        drawn["format"]
    );

    // Discard from the page: the episode ends and the counter says so.
    cdp.eval("document.getElementById('discard').click(); true")
        .await;
    cdp.wait_for(
        "mateConsole.lastStatus.episode_state === 'discarded' && mateConsole.lastStatus.episodes.discarded === 1",
        Duration::from_secs(10),
    )
    .await;
    drop(cdp);
    drop(browser);
    // Let the recorder close the file.
    let deadline = Instant::now() + Duration::from_secs(20);
    let file = loop {
        let files = mcap_files(&out);
        let closed = files
            .iter()
            .find(|f| std::fs::read(f).is_ok_and(|b| b.len() > 8 && b.ends_with(b"\x89MCAP0\r\n")));
        if let Some(f) = closed {
            break f.clone();
        }
        assert!(Instant::now() < deadline, "the episode file was not closed");
        std::thread::sleep(Duration::from_millis(200));
    };
    drop(procs);

    let bytes = std::fs::read(&file).expect("read");
    let mut walked = false;
    let mut gripped = false;
    let mut pinched = false;
    let mut reason = String::new();
    for m in mcap::MessageStream::new(&bytes).expect("mcap") {
        let m = m.expect("message");
        match m.channel.schema.as_ref().map(|s| s.name.as_str()) {
            Some("mate.v1.RobotState") => {
                let s: v1::RobotState = mate_codec::decode_untagged(&m.data).expect("state");
                let applied = s.applied_command.unwrap_or_default();
                if s.robot_index == 0 {
                    walked |= applied.base_vx_mps > 0.5;
                    // Left hand closed by the XR trigger (left hand joints are 0..7).
                    gripped |= applied
                        .hand_joint_target_rad
                        .iter()
                        .take(7)
                        .any(|v| v.abs() > 0.3);
                    // Right hand (joints 7..14) closed by the tracked hand's pinch.
                    pinched |= applied
                        .hand_joint_target_rad
                        .iter()
                        .skip(7)
                        .any(|v| v.abs() > 0.3);
                }
            }
            Some("mate.v1.Event") => {
                if let Ok(v1::Event {
                    kind: Some(v1::event::Kind::EpisodeEnded(e)),
                    ..
                }) = mate_codec::decode_untagged::<v1::Event>(&m.data)
                {
                    reason = e.reason;
                }
            }
            _ => {}
        }
    }
    assert!(walked, "the recording holds robot 0's walk command");
    assert!(gripped, "the recording holds the XR trigger's hand closure");
    assert!(
        pinched,
        "the recording holds the tracked hand's pinch closure"
    );
    assert_eq!(reason, "discarded by operator");
    let _ = std::fs::remove_dir_all(out);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_console_serves_https_and_wss_as_a_secure_context() {
    let Some(chrome) = chromium() else {
        eprintln!(
            "SKIPPED: no Chromium on this machine (`apt-get install chromium`; .ci/run installs it)"
        );
        return;
    };
    let (ep, out) = (endpoint(), temp_dir("console-tls"));
    let (cert, key) = (out.join("cert.pem"), out.join("key.pem"));
    let made = Command::new("openssl")
        .args([
            "req",
            "-x509",
            "-newkey",
            "ec",
            "-pkeyopt",
            "ec_paramgen_curve:prime256v1",
            "-nodes",
            "-days",
            "1",
            "-subj",
            "/CN=localhost",
            "-addext",
            "subjectAltName=IP:127.0.0.1,DNS:localhost",
            "-keyout",
        ])
        .arg(&key)
        .arg("-out")
        .arg(&cert)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .expect("openssl must be installed (.ci/run installs it)");
    assert!(made.success(), "self-signed certificate");
    let mut procs = Procs(Vec::new());
    procs
        .0
        .push(spawn(&["authority", "--session", "tls", "--listen", &ep]));
    std::thread::sleep(Duration::from_millis(300));
    let (cert_arg, key_arg) = (
        cert.to_str().expect("utf-8").to_owned(),
        key.to_str().expect("utf-8").to_owned(),
    );
    let mut gateway = spawn_captured(&[
        "gateway",
        "--robot",
        "0",
        "--session",
        "tls",
        "--connect",
        &ep,
        "--console",
        "127.0.0.1:0",
        "--console-cert",
        &cert_arg,
        "--console-key",
        &key_arg,
    ]);
    let console = console_url(&mut gateway, Duration::from_secs(30));
    procs.0.push(gateway);
    assert!(console.url.starts_with("https://"), "{}", console.url);
    // Plain HTTP on the TLS port gets no page.
    assert!(
        http_get(console.port, "/").is_none_or(|b| !b.contains("MATE operator console")),
        "the TLS console answered plain HTTP"
    );
    // The certificate is self-signed, so the browser is told to accept it; the page is then a
    // secure context (WebXR's requirement) and its WebSocket is wss:.
    let (browser, mut cdp) = open_page(
        &chrome,
        &out,
        &console.url,
        &["--ignore-certificate-errors"],
    )
    .await;
    cdp.wait_for(
        "!!(window.mateConsole && mateConsole.connected && mateConsole.lastStatus)",
        Duration::from_secs(20),
    )
    .await;
    let secure = cdp
        .eval("[window.isSecureContext, location.protocol]")
        .await;
    assert_eq!(secure, json!([true, "https:"]));

    // The stereo renderer's format: a side-by-side JPEG (here a 640×320 JPEG the browser itself
    // encodes from its page) published on robot 0's `head_stereo` camera reaches the page as a
    // decoded image, shown whole, and as the left half only in left-eye mode.
    let jpeg = cdp
        .call(
            "Page.captureScreenshot",
            json!({"format": "jpeg", "quality": 80,
                   "clip": {"x": 0, "y": 0, "width": 640, "height": 320, "scale": 1}}),
        )
        .await;
    let jpeg = base64_decode(jpeg["data"].as_str().expect("jpeg"));
    assert!(jpeg.starts_with(&[0xFF, 0xD8]), "a JPEG");
    let mesh = mate_mesh::MeshConfig {
        mode: mate_mesh::Mode::Peer,
        connect: vec![ep.clone()],
        listen: Vec::new(),
        scouting: false,
        zenoh_config: None,
        cfg: Vec::new(),
    };
    let session = mesh.open().await.expect("zenoh session");
    let keys = mate_keyspace::Keys::new("tls").expect("keys");
    let camera: mate_mesh::Publisher<v1::CameraFrame> =
        mate_mesh::Publisher::declare(&session, keys.camera(0, "head_stereo").expect("camera key"))
            .await
            .expect("camera publisher");
    let frame = v1::CameraFrame {
        tick: 1,
        robot_index: 0,
        camera: "head_stereo".into(),
        format: "jpeg".into(),
        width: 640,
        height: 320,
        data: jpeg,
        renderer_id: "console-test".into(),
    };
    let publishing = tokio::spawn(async move {
        loop {
            camera.put(&frame).await.expect("publish frame");
            tokio::time::sleep(Duration::from_millis(100)).await;
        }
    });
    cdp.wait_for(
        "mateConsole.frameFormat === 'jpeg' && mateConsole.frameSize[0] === 640 && document.getElementById('view').width === 640",
        Duration::from_secs(10),
    )
    .await;
    cdp.eval("document.getElementById('eye').click(); true")
        .await;
    cdp.wait_for(
        "document.getElementById('view').width === 320 && document.getElementById('view').height === 320",
        Duration::from_secs(5),
    )
    .await;
    publishing.abort();
    drop(cdp);
    drop(browser);
    drop(procs);
    let _ = std::fs::remove_dir_all(out);
}

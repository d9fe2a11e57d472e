//! Tests of the console server beside the socket tests (`socket_tests`).

use super::*;

fn ended(id: &str, outcome: v1::EpisodeOutcome) -> v1::Event {
    v1::Event {
        kind: Some(v1::event::Kind::EpisodeEnded(v1::EpisodeEnded {
            episode_id: id.into(),
            outcome: outcome as i32,
            ..v1::EpisodeEnded::default()
        })),
        ..v1::Event::default()
    }
}

fn started(id: &str) -> v1::Event {
    v1::Event {
        kind: Some(v1::event::Kind::EpisodeStarted(v1::EpisodeStarted {
            episode_id: id.into(),
            ..v1::EpisodeStarted::default()
        })),
        ..v1::Event::default()
    }
}

#[test]
fn only_successes_count_toward_the_amortized_time() {
    let mut book = EpisodeBook::default();
    book.on_event(&started("a"));
    book.on_event(&ended("a", v1::EpisodeOutcome::Failure));
    assert_eq!(book.amortized_secs(), None);
    book.on_event(&started("b"));
    book.discard_pending = Some("b".into());
    book.on_event(&ended("b", v1::EpisodeOutcome::Success));
    assert_eq!((book.discarded, book.succeeded), (1, 0));
    book.on_event(&started("c"));
    std::thread::sleep(Duration::from_millis(20));
    book.on_event(&ended("c", v1::EpisodeOutcome::Success));
    assert_eq!((book.started, book.succeeded, book.failed), (3, 1, 1));
    let secs = book.amortized_secs().expect("one success");
    assert!((0.02..1.0).contains(&secs), "{secs}");
}

#[test]
fn camera_messages_carry_their_header_length() {
    let frame = v1::CameraFrame {
        format: "mono8".into(),
        width: 2,
        height: 1,
        data: vec![7, 9],
        ..v1::CameraFrame::default()
    };
    let m = camera_message(&frame);
    let n = u32::from_le_bytes([m[0], m[1], m[2], m[3]]) as usize;
    let header: serde_json::Value = serde_json::from_slice(&m[4..4 + n]).expect("json");
    assert_eq!(header["format"], "mono8");
    assert_eq!(&m[4 + n..], &[7, 9]);
}

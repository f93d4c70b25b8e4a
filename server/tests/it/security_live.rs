//! The live WebSocket endpoints cap what a viewer sends (1009) and how many
//! connections a user holds (1008).

use crate::common::*;
use futures_util::{SinkExt, StreamExt};
use std::time::{Duration, Instant};
use tokio_tungstenite::tungstenite::Message;

/// The close code the server ends a WebSocket with (None: it ended without one or
/// did not end before `deadline`).
async fn close_code(ws: &mut Ws, deadline: Duration) -> Option<u16> {
    let until = tokio::time::Instant::now() + deadline;
    while let Ok(Some(msg)) = tokio::time::timeout_at(until, ws.next()).await {
        match msg {
            Ok(Message::Close(Some(f))) => return Some(u16::from(f.code)),
            Ok(Message::Close(None)) | Err(_) => return None,
            _ => {}
        }
    }
    None
}

#[tokio::test(flavor = "multi_thread")]
async fn live_streams_cap_what_viewers_send_and_how_many_they_open() {
    let dir = tempfile::tempdir().unwrap();
    let s = Server::start(dir.path(), &[]);
    class(&s, &["alice"]).await;
    let alice = Api::login(&s, "alice", "alice-password").await;
    // A 64 kB message to a send-only stream: closed with 1009 (message too big).
    let mut ws = alice.ws("/api/rigs/sim-1/live").await.unwrap();
    ws.send(Message::Text("x".repeat(64 * 1024).into()))
        .await
        .unwrap();
    assert_eq!(
        close_code(&mut ws, Duration::from_secs(10)).await,
        Some(1009)
    );
    // Eight connections are fine; the ninth is closed with 1008 (policy).
    let mut open = Vec::new();
    for _ in 0..8 {
        let mut ws = alice.ws("/api/rigs/sim-1/live").await.unwrap();
        let first = tokio::time::timeout(Duration::from_secs(10), ws.next())
            .await
            .unwrap();
        assert!(matches!(first, Some(Ok(Message::Text(_)))), "{first:?}");
        open.push(ws);
    }
    let mut ninth = alice.ws("/api/rigs/sim-1/live").await.unwrap();
    assert_eq!(
        close_code(&mut ninth, Duration::from_secs(10)).await,
        Some(1008)
    );
    // Closing one frees a place.
    let mut one = open.pop().unwrap();
    one.close(None).await.unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    loop {
        let mut ws = alice.ws("/api/rigs/sim-1/live").await.unwrap();
        match tokio::time::timeout(Duration::from_secs(10), ws.next()).await {
            Ok(Some(Ok(Message::Text(_)))) => break,
            _ => assert!(Instant::now() < deadline, "no place freed"),
        }
    }
}

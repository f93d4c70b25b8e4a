//! Limits of the live WebSocket endpoints. They only send, so what a viewer sends is
//! capped at a few kB a message (a 64 MB message buffered per connection is how five
//! viewers took 400 MB), and each user holds a bounded number of live connections.
//! Offenders are closed with the RFC 6455 close code that says why (section 7.4.1):
//! 1009 for a message too big, 1008 for one connection too many.

use axum::extract::ws::{close_code, CloseFrame, Message, WebSocketUpgrade};
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

/// Largest message or frame a viewer may send (bytes).
pub const MAX_CLIENT_MESSAGE_BYTES: usize = 4096;
/// Live connections one user may hold at once (a few tabs and a spectator view).
pub const MAX_CONNECTIONS_PER_USER: usize = 8;

/// The upgrade with the size caps applied.
pub fn limit(ws: WebSocketUpgrade) -> WebSocketUpgrade {
    ws.max_message_size(MAX_CLIENT_MESSAGE_BYTES)
        .max_frame_size(MAX_CLIENT_MESSAGE_BYTES)
}

/// Judge what the viewer sent: `Ok` to go on, `Err(None)` when it left, or
/// `Err(Some(frame))` to close it for breaking a limit.
pub fn from_viewer(msg: Option<Result<Message, axum::Error>>) -> Result<(), Option<CloseFrame>> {
    match msg {
        Some(Ok(Message::Close(_))) | None => Err(None),
        Some(Ok(_)) => Ok(()),
        Some(Err(e)) => {
            let inner = e.into_inner();
            let too_big = matches!(
                inner.downcast_ref::<tungstenite::Error>(),
                Some(tungstenite::Error::Capacity(_))
            );
            Err(Some(if too_big {
                CloseFrame {
                    code: close_code::SIZE,
                    reason: format!(
                        "messages to a live stream are limited to {MAX_CLIENT_MESSAGE_BYTES} bytes"
                    )
                    .into(),
                }
            } else {
                CloseFrame {
                    code: close_code::PROTOCOL,
                    reason: "protocol error".into(),
                }
            }))
        }
    }
}

/// Open live connections per user.
#[derive(Debug, Default)]
pub struct LiveConnections {
    open: Arc<Mutex<HashMap<i64, usize>>>,
}

/// One open connection; dropping it frees the place.
#[derive(Debug)]
pub struct Slot {
    open: Arc<Mutex<HashMap<i64, usize>>>,
    user: i64,
}

impl Drop for Slot {
    fn drop(&mut self) {
        let mut m = self.open.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(n) = m.get_mut(&self.user) {
            *n -= 1;
            if *n == 0 {
                m.remove(&self.user);
            }
        }
    }
}

impl LiveConnections {
    /// A place for one more connection of `user`, or the close frame refusing it.
    pub fn acquire(&self, user: i64) -> Result<Slot, CloseFrame> {
        let mut m = self.open.lock().unwrap_or_else(|e| e.into_inner());
        let n = m.entry(user).or_insert(0);
        if *n >= MAX_CONNECTIONS_PER_USER {
            return Err(CloseFrame {
                code: close_code::POLICY,
                reason: format!(
                    "at most {MAX_CONNECTIONS_PER_USER} live connections per user: close one first"
                )
                .into(),
            });
        }
        *n += 1;
        Ok(Slot {
            open: self.open.clone(),
            user,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn places_are_counted_and_freed() {
        let c = LiveConnections::default();
        let slots: Vec<_> = (0..MAX_CONNECTIONS_PER_USER)
            .map(|_| c.acquire(1).unwrap())
            .collect();
        assert_eq!(c.acquire(1).unwrap_err().code, close_code::POLICY);
        assert!(c.acquire(2).is_ok());
        drop(slots);
        assert!(c.acquire(1).is_ok());
        assert!(c.open.lock().unwrap().get(&1).is_none());
    }
}

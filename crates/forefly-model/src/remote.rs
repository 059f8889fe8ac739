//! Devices of other machines, over burn 0.22's remote backend: a worker
//! serves its local device ([`serve`], `cargo xtask serve`) and a trainer
//! opens it as one more device ([`remote_device`], `--devices ws://HOST:PORT`).
//!
//! Behind the `remote` (client) and `remote-server` (worker) features: burn's
//! remote backend brings tokio, axum and iroh (about 200 crates), which the
//! default build does not need. Without them both functions are errors that
//! say how to rebuild. WebSocket is unauthenticated and unencrypted: for
//! loopback and trusted networks (docs/scale.md).

use burn::tensor::Device;

use crate::error::{ModelError, Result};

/// How long [`remote_device`] waits for a worker that does not answer:
/// burn's own connection retries (250 ms doubling to 8 s, 15.75 s in all)
/// bound it; this crate adds no wait of its own.
pub const CONNECT_RETRIES_S: f64 = 15.75;

/// Whether this build can open remote devices (the `remote` feature).
pub const REMOTE: bool = cfg!(feature = "remote");

/// The device a worker serves at `url` (`ws://host:port`, served by
/// [`serve`]), connected and handshaken; a worker that is down gives an
/// error naming `url` once burn's retries ([`CONNECT_RETRIES_S`]) run out.
pub fn remote_device(url: &str) -> Result<Device> {
    if !(url.starts_with("ws://") || url.starts_with("wss://")) {
        return Err(ModelError::Device {
            name: url.into(),
            reason: "a remote device is a WebSocket address, ws://HOST:PORT".into(),
        });
    }
    open(url)
}

#[cfg(feature = "remote")]
fn open(url: &str) -> Result<Device> {
    use burn::remote::RemoteHost;
    Device::remote_options(&RemoteHost::websocket(url))
        .init()
        .map_err(|e| ModelError::Device {
            name: url.into(),
            reason: format!(
                "the worker cannot be reached ({e}); is `cargo xtask serve` running there?"
            ),
        })
}

#[cfg(not(feature = "remote"))]
fn open(url: &str) -> Result<Device> {
    Err(ModelError::Device {
        name: url.into(),
        reason: "this build has no remote backend (rebuild with --features remote, e.g. \
                 `cargo run --release -p xtask --features remote -- ...`)"
            .into(),
    })
}

/// Serves `device` (a local CPU device: flex or ndarray) to remote clients
/// on `listener` until the process receives Ctrl+C or SIGTERM, calling
/// `on_session` with each client's address as it opens a session. An error
/// when the device cannot be served or the build has no `remote-server`.
pub fn serve(
    listener: std::net::TcpListener,
    device: Device,
    on_session: impl Fn(&str) + Send + Sync + 'static,
) -> Result<()> {
    let name = listener
        .local_addr()
        .map_or_else(|_| "ws://?".to_owned(), |a| format!("ws://{a}"));
    serve_impl(listener, name, device, on_session)
}

#[cfg(feature = "remote-server")]
fn serve_impl(
    listener: std::net::TcpListener,
    name: String,
    device: Device,
    on_session: impl Fn(&str) + Send + Sync + 'static,
) -> Result<()> {
    use burn::server::{AuthorizationRequest, RemoteServer, WebSocketTransport};
    RemoteServer::new([device])
        .with_authorizer(move |r: AuthorizationRequest<'_>| {
            on_session(&r.client.to_string());
            Ok(())
        })
        .serve(WebSocketTransport::from_listener(listener))
        .map_err(|e| ModelError::Device {
            name,
            reason: format!("serving failed: {e}"),
        })
}

#[cfg(not(feature = "remote-server"))]
fn serve_impl(
    _listener: std::net::TcpListener,
    name: String,
    _device: Device,
    _on_session: impl Fn(&str) + Send + Sync + 'static,
) -> Result<()> {
    Err(ModelError::Device {
        name,
        reason: "this build has no remote server (rebuild with --features remote, e.g. \
                 `cargo run --release -p xtask --features remote -- serve ...`)"
            .into(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_remote_device_is_a_websocket_address() {
        let err = remote_device("http://127.0.0.1:1").expect_err("not ws");
        assert!(err.to_string().contains("ws://HOST:PORT"), "{err}");
    }
}

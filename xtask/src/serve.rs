//! `cargo xtask serve`: a worker serving one local device to trainers on
//! other machines over burn's remote backend (`train --devices
//! ws://HOST:PORT,...`, docs/scale.md). Needs the `remote` feature.

use std::io::Write;
use std::net::TcpListener;

use anyhow::{Context, Result, bail};
use forefly_model::DeviceSpec;

#[derive(clap::Args, Debug)]
pub(crate) struct Args {
    /// Address and port to listen on (`0.0.0.0:7070` for every interface;
    /// port 0 picks a free one, printed at start). WebSocket is neither
    /// authenticated nor encrypted: listen on a trusted network only.
    #[arg(long, default_value = "127.0.0.1:7070")]
    listen: String,
    /// The local device to serve: flex, ndarray, wgpu or wgpu:N.
    #[arg(long, default_value = "flex")]
    device: DeviceSpec,
}

pub(crate) fn run(args: &Args) -> Result<()> {
    if args.device.is_remote() {
        bail!(
            "--device {}: a worker serves a device of its own machine (flex, ndarray or wgpu[:N])",
            args.device
        );
    }
    if !forefly_model::REMOTE {
        bail!(
            "this build has no remote backend: rebuild with `cargo run --release -p xtask --features remote -- serve ...`"
        );
    }
    let device = args.device.device()?;
    let listener =
        TcpListener::bind(&args.listen).with_context(|| format!("--listen {}", args.listen))?;
    let addr = listener.local_addr().context("the listening address")?;
    // The line a script (or the tests) waits for: the port is bound.
    println!(
        "serving {} on ws://{addr} (Ctrl-C or SIGTERM stops)",
        args.device
    );
    std::io::stdout().flush().ok();
    forefly_model::serve(listener, device, move |client| {
        println!("session from {client}");
        std::io::stdout().flush().ok();
    })?;
    println!("stopped");
    Ok(())
}

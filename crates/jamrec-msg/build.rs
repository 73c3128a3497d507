//! Generates the Rust message types from `schemas/` with prost-build, parsing
//! the `.proto` files with protox (pure Rust: no `protoc` on any machine).
//! The encoded FileDescriptorSet is kept too: MCAP channels carry it as their
//! schema so that any protobuf-aware reader can decode the recordings.

use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    // The schemas live at the top of the workspace (the design card).
    let proto = "../../schemas/jamrec/v1/messages.proto";
    println!("cargo:rerun-if-changed={proto}");
    let mut fds = protox::compile([proto], ["../../schemas"])?;
    // Comments and source positions are not needed to decode; without them
    // the descriptor stored with every MCAP channel schema is a fifth as large.
    for file in &mut fds.file {
        file.source_code_info = None;
    }
    let out = PathBuf::from(std::env::var("OUT_DIR")?);
    std::fs::write(
        out.join("jamrec_v1_descriptor.bin"),
        prost::Message::encode_to_vec(&fds),
    )?;
    let mut config = prost_build::Config::new();
    config
        .type_attribute(".", "#[derive(serde::Serialize, serde::Deserialize)]")
        .message_attribute(".", "#[serde(default)]");
    config.compile_fds(fds)?;
    Ok(())
}

//! Generated protobuf types (build.rs, from rig-daemon/proto/) and the schema descriptor sets.
#![allow(missing_docs, clippy::all, clippy::pedantic)]

/// package rig
pub mod rig {
    include!(concat!(env!("OUT_DIR"), "/rig.rs"));
}
/// package foxglove
pub mod foxglove {
    include!(concat!(env!("OUT_DIR"), "/foxglove.rs"));
}
/// package google.protobuf (only Timestamp)
pub mod google {
    pub mod protobuf {
        include!(concat!(env!("OUT_DIR"), "/google.protobuf.rs"));
    }
}

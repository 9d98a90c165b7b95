//! Compiles the MCAP log's protobuf schemas (proto/) with protox, a pure-Rust protobuf compiler, so a
//! fresh machine needs no protoc binary:
//!
//! - `$OUT_DIR/<package>.rs`: prost types for the logger and the reader (prost-build, from the descriptors);
//! - `$OUT_DIR/<full message name>.fds`: for each logged message, a serialised `FileDescriptorSet` with the
//!   message's file and every file it imports (dependencies first), written as the MCAP schema data.

use std::collections::HashMap;
use std::path::PathBuf;

/// The files with a logged message, and that message's full name.
const SCHEMAS: &[(&str, &str)] = &[
    ("rig/State.proto", "rig.State"),
    ("rig/Timing.proto", "rig.Timing"),
    ("rig/Params.proto", "rig.Params"),
    ("rig/Experiment.proto", "rig.ExperimentStep"),
    ("foxglove/Log.proto", "foxglove.Log"),
];

fn main() {
    println!("cargo:rerun-if-changed=proto");
    let out = PathBuf::from(std::env::var_os("OUT_DIR").expect("cargo sets OUT_DIR"));
    let files: Vec<&str> = SCHEMAS.iter().map(|(f, _)| *f).collect();

    let mut compiler = protox::Compiler::new(["proto"]).unwrap_or_else(|e| panic!("proto/: {e}"));
    compiler.include_imports(true).include_source_info(false);
    compiler.open_files(&files).unwrap_or_else(|e| panic!("compiling rig-daemon/proto: {e:?}"));
    let fds = compiler.file_descriptor_set();

    let by_name: HashMap<&str, &prost_types::FileDescriptorProto> = fds.file.iter().map(|f| (f.name(), f)).collect();
    for (file, message) in SCHEMAS {
        let mut order = Vec::new();
        add_with_deps(file, &by_name, &mut order);
        let set = prost_types::FileDescriptorSet { file: order.into_iter().cloned().collect() };
        let path = out.join(format!("{message}.fds"));
        std::fs::write(&path, prost::Message::encode_to_vec(&set))
            .unwrap_or_else(|e| panic!("writing {}: {e}", path.display()));
    }

    prost_build::Config::new()
        .compile_well_known_types()
        .compile_fds(fds)
        .unwrap_or_else(|e| panic!("generating Rust from rig-daemon/proto: {e}"));
}

/// Depth-first: every import before the file that imports it, each file once.
fn add_with_deps<'a>(
    file: &str,
    by_name: &HashMap<&str, &'a prost_types::FileDescriptorProto>,
    order: &mut Vec<&'a prost_types::FileDescriptorProto>,
) {
    let fd = by_name.get(file).unwrap_or_else(|| panic!("{file} missing from the descriptor set"));
    if order.iter().any(|f| f.name() == file) {
        return;
    }
    for dep in &fd.dependency {
        add_with_deps(dep, by_name, order);
    }
    order.push(fd);
}

//! `scripts/setup-system.sh` decides what to install by looking for the files the build loads.
//! These tests run its detection (dry run) against fake root trees, so a check that matches a
//! look-alike file (as `libclang*.so*` matched `libclang-cpp.so.14`) fails here.

use std::path::{Path, PathBuf};
use std::process::Command;

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/setup-system.sh")
}

/// The packages the script would install for the tree `root`.
fn would_install(root: &Path) -> Vec<String> {
    let out = Command::new("bash")
        .arg(script())
        .env("TERRAPLAN_SETUP_ROOT", root)
        .env("TERRAPLAN_SETUP_DRY_RUN", "1")
        .output()
        .expect("bash runs");
    assert!(out.status.success(), "setup dry run failed: {}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout).trim().to_string();
    if text == "setup: nothing to install" {
        return Vec::new();
    }
    let list = text.strip_prefix("setup: would install ").unwrap_or_else(|| panic!("unexpected output {text:?}"));
    list.split_whitespace().map(str::to_string).collect()
}

fn touch(root: &Path, rel: &str) {
    let p = root.join(rel.trim_start_matches('/'));
    std::fs::create_dir_all(p.parent().unwrap()).unwrap();
    std::fs::write(p, b"").unwrap();
}

/// Every file a complete machine has, one per package.
const COMPLETE: &[&str] = &[
    "/usr/bin/cmake",
    "/usr/bin/g++",
    "/usr/bin/pkg-config",
    "/usr/lib/llvm-14/lib/libclang-14.so.1",
    "/usr/bin/gdal-config",
    "/usr/include/gdal/gdal.h",
    "/usr/share/proj/egm96_15.gtx",
    "/usr/include/fontconfig/fontconfig.h",
    "/usr/include/freetype2/ft2build.h",
    "/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
    "/usr/bin/xmllint",
];

#[test]
fn libclang_cpp_alone_does_not_count_as_libclang() {
    let dir = tempfile::tempdir().unwrap();
    for f in COMPLETE.iter().filter(|f| !f.contains("libclang")) {
        touch(dir.path(), f);
    }
    // What the base image ships: the C++ interface library, which bindgen cannot load.
    touch(dir.path(), "/usr/lib/llvm-14/lib/libclang-cpp.so.14");
    touch(dir.path(), "/usr/lib/x86_64-linux-gnu/libclang-cpp.so.14");
    assert_eq!(would_install(dir.path()), vec!["libclang-dev".to_string()]);
}

#[test]
fn each_libclang_name_bindgen_loads_is_accepted() {
    for name in [
        "/usr/lib/llvm-14/lib/libclang.so",
        "/usr/lib/llvm-16/lib/libclang-16.so.1",
        "/usr/lib/x86_64-linux-gnu/libclang-14.so.1",
        "/usr/lib/x86_64-linux-gnu/libclang.so.1",
    ] {
        let dir = tempfile::tempdir().unwrap();
        for f in COMPLETE.iter().filter(|f| !f.contains("libclang")) {
            touch(dir.path(), f);
        }
        touch(dir.path(), name);
        assert!(would_install(dir.path()).is_empty(), "{name} should satisfy the libclang check");
    }
}

#[test]
fn a_complete_tree_needs_nothing_and_an_empty_one_needs_everything() {
    let dir = tempfile::tempdir().unwrap();
    for f in COMPLETE {
        touch(dir.path(), f);
    }
    assert!(would_install(dir.path()).is_empty());
    let empty = tempfile::tempdir().unwrap();
    let all = would_install(empty.path());
    for pkg in [
        "cmake",
        "g++",
        "pkg-config",
        "libclang-dev",
        "libgdal-dev",
        "proj-data",
        "libfontconfig1-dev",
        "libfreetype6-dev",
        "fonts-dejavu-core",
        "libxml2-utils",
    ] {
        assert!(all.iter().any(|p| p == pkg), "{pkg} missing from {all:?}");
    }
}

#[test]
fn gdal_needs_both_its_config_tool_and_its_headers() {
    let dir = tempfile::tempdir().unwrap();
    for f in COMPLETE.iter().filter(|f| !f.contains("gdal.h")) {
        touch(dir.path(), f);
    }
    assert_eq!(would_install(dir.path()), vec!["libgdal-dev".to_string()]);
}

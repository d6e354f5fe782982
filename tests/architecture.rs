//! The layering the compiler cannot see on its own: the core crate stays pure
//! and the driver crate stays free of the application's heavy dependencies
//! (and of the URDF reader, unless its `urdf` feature asks for it).
//! Read off `cargo tree`, so a new dependency anywhere below a crate counts.

use std::process::Command;

/// The crates that `cargo tree` lists below `package` (normal and build
/// dependencies, the package itself included), one name per entry.
fn dependencies_of(package: &str) -> Vec<String> {
    dependencies_with(package, &[])
}

/// [`dependencies_of`] with the package's `features` (none: its defaults).
fn dependencies_with(package: &str, features: &[&str]) -> Vec<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args([
            "tree",
            "--offline",
            "--edges",
            "normal,build",
            "--prefix",
            "none",
        ])
        .args(["--format", "{p}", "--package", package])
        .args(features.iter().flat_map(|f| ["--features", *f]))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("cargo tree runs");
    assert!(
        out.status.success(),
        "cargo tree -p {package} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).expect("utf-8");
    let names: Vec<String> = text
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_string)
        .collect();
    assert!(
        names.iter().any(|n| n == package),
        "cargo tree -p {package} did not list the package itself:\n{text}"
    );
    names
}

fn assert_none_of(package: &str, forbidden: &[&str]) {
    let deps = dependencies_of(package);
    let found: Vec<&str> = forbidden
        .iter()
        .copied()
        .filter(|f| deps.iter().any(|d| d == f))
        .collect();
    assert!(
        found.is_empty(),
        "{package} must not depend on {found:?} (cargo tree -p {package})"
    );
}

#[test]
fn the_core_depends_on_nalgebra_and_serde_only() {
    assert_none_of(
        "pointwise-core",
        &[
            "iceoryx2",
            "tracing",
            "tracing-subscriber",
            "clap",
            "plotters",
            "mcap",
            "toml",
            "serde_json",
            "libc",
            "core_affinity",
            "pointwise-driver",
            "pointwise",
        ],
    );
    let deps = dependencies_of("pointwise-core");
    assert!(deps.iter().any(|d| d == "nalgebra") && deps.iter().any(|d| d == "serde"));
}

#[test]
fn the_driver_crate_has_nothing_for_plots_recordings_or_the_cli() {
    assert_none_of(
        "pointwise-driver",
        &[
            "clap",
            "plotters",
            "mcap",
            "dejavu",
            "png",
            "indicatif",
            "pointwise",
        ],
    );
}

#[test]
fn the_driver_crate_reads_urdf_only_with_its_urdf_feature() {
    // What a hardware author's `pointwise-driver` (no features) brings: no
    // URDF reader and none of the XML parsers below it.
    let xml = ["urdf-rs", "serde-xml-rs", "xml-rs", "quick-xml", "RustyXML"];
    assert_none_of("pointwise-driver", &xml);
    let with = dependencies_with("pointwise-driver", &["urdf"]);
    assert!(
        with.iter().any(|d| d == "urdf-rs"),
        "pointwise-driver --features urdf has no urdf-rs"
    );
    // Every package that loads arm scenarios asks for it.
    for package in ["pointwise", "plant-sim", "pointwise-recorder"] {
        assert!(
            dependencies_of(package).iter().any(|d| d == "urdf-rs"),
            "{package} reads arm scenarios: it needs pointwise-driver's `urdf` feature"
        );
    }
}

#[test]
fn plant_sim_is_a_driver_built_on_the_driver_and_core_crates_alone() {
    let deps = dependencies_of("plant-sim");
    assert!(deps.iter().any(|d| d == "pointwise-driver"));
    assert!(deps.iter().any(|d| d == "pointwise-core"));
    assert!(
        !deps.iter().any(|d| d == "pointwise"),
        "plant-sim must not depend on the pointwise application"
    );
}

#[test]
fn the_controller_and_plant_binaries_have_no_foxglove_sdk_and_no_tokio() {
    // `pointwise controller` is the `pointwise` binary: the Foxglove SDK and
    // the tokio runtime of its WebSocket server live in pointwise-recorder,
    // a binary of its own.
    for package in ["pointwise", "plant-sim", "pointwise-driver"] {
        assert_none_of(
            package,
            &[
                "foxglove",
                "tokio",
                "tokio-tungstenite",
                "pointwise-recorder",
            ],
        );
    }
    let recorder = dependencies_of("pointwise-recorder");
    assert!(recorder.iter().any(|d| d == "foxglove"));
    assert!(
        !recorder.iter().any(|d| d == "pointwise"),
        "the recorder builds on the driver and core crates, not on the application"
    );
}

#[test]
fn zenoh_lives_in_the_bridge_alone() {
    // `pointwise record --zenoh` and `status --zenoh` run the
    // pointwise-bridge binary; neither the daemons nor their libraries link
    // Zenoh or the tokio runtime under it.
    for package in [
        "pointwise",
        "plant-sim",
        "pointwise-driver",
        "pointwise-core",
        "pointwise-recorder",
    ] {
        assert_none_of(
            package,
            &["zenoh", "zenoh-transport", "zenoh-link", "pointwise-bridge"],
        );
    }
    for package in [
        "pointwise",
        "plant-sim",
        "pointwise-driver",
        "pointwise-core",
    ] {
        assert_none_of(package, &["tokio"]);
    }
    let bridge = dependencies_of("pointwise-bridge");
    assert!(bridge.iter().any(|d| d == "zenoh"));
    assert!(
        !bridge.iter().any(|d| d == "pointwise"),
        "the bridge builds on the driver, recorder and core crates, not on the application"
    );
}

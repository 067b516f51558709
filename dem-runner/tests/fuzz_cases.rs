//! Random and mutated case files and overrides (issue 12): parsing, validation, the size
//! estimate and, for what is accepted and small, the packing and the DEM set-up never panic,
//! and every refusal names a key.

use bemdem_model::case::Case;
use bemdem_model::limits::{Estimate, Limits, Use};
use proptest::prelude::*;

const CASES: [&str; 4] = [
    include_str!("../../data/cases/cavity-coupled-35cm.toml"),
    include_str!("../../data/cases/rod-dem.toml"),
    include_str!("../../data/cases/cavity-bem.toml"),
    include_str!("../../data/cases/cavity-fracture.toml"),
];

const KEYS: [&str; 24] = [
    "model.thickness",
    "material.young",
    "material.poisson",
    "material.density",
    "geometry.kind",
    "geometry.inner_radius",
    "geometry.outer_radius",
    "geometry.length",
    "geometry.height",
    "geometry.dem_length",
    "geometry.element_length",
    "packing.kind",
    "packing.d_ref",
    "packing.spread",
    "packing.seed",
    "packing.solid_fraction",
    "contact.f_e",
    "contact.friction_angle",
    "time.dt",
    "time.duration",
    "bem.cq_points",
    "bem.cq_eps",
    "load.magnitude",
    "output.frames",
];

const VALUES: [&str; 22] = [
    "0",
    "-1",
    "1e-300",
    "1e300",
    "nan",
    "inf",
    "-inf",
    "\"inf\"",
    "0.5",
    "0.99",
    "1",
    "2",
    "1e9",
    "18446744073709551615",
    "-9223372036854775808",
    "\"irregular\"",
    "\"rod\"",
    "\"x\"",
    "[1, 2]",
    "{ a = 1 }",
    "0.001",
    "100",
];

/// Small enough to build here in a moment.
fn small() -> Limits {
    Limits {
        max_particles: 3000.0,
        max_bem_nodes: 400.0,
        max_steps: 2e5,
        max_memory: 2e9,
        ..Limits::default()
    }
}

fn exercise(text: &str, overrides: &[String]) {
    let case = match Case::from_toml(text, overrides) {
        Ok(c) => c,
        Err(e) => {
            // Refusals say which key (or the syntax) is wrong.
            let m = e.to_string();
            assert!(m.contains(':') && !m.is_empty(), "{m}");
            return;
        }
    };
    let estimate = Estimate::of(&case);
    if small().check(&estimate, Use::RunMapped).is_err() || !case.has_dem() {
        return;
    }
    if let Ok(packing) = dem_runner::run::packing_of(&case) {
        let _ = bemdem_dem::setup::build_system(&case, &packing);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, .. ProptestConfig::default() })]

    #[test]
    fn overrides_of_any_key_with_any_value_never_panic(
        which in 0..CASES.len(),
        sets in proptest::collection::vec((0..KEYS.len(), 0..VALUES.len()), 1..4),
    ) {
        let overrides: Vec<String> = sets.iter().map(|&(k, v)| format!("{}={}", KEYS[k], VALUES[v])).collect();
        exercise(CASES[which], &overrides);
    }

    #[test]
    fn mutated_case_text_never_panics(
        which in 0..CASES.len(),
        edits in proptest::collection::vec((any::<u16>(), any::<u8>()), 1..6),
    ) {
        let mut bytes = CASES[which].as_bytes().to_vec();
        for (at, b) in edits {
            let i = at as usize % bytes.len();
            bytes[i] = b;
        }
        if let Ok(text) = String::from_utf8(bytes) {
            exercise(&text, &[]);
        }
    }
}

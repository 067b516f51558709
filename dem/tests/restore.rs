//! A system restored from its state continues bit for bit (the basis of checkpoints), through
//! bond breaks, new contacts and neighbour rebuilds.

use bemdem_dem::setup::build_system;
use bemdem_model::case::Case;
use bemdem_model::packing::generate;

#[test]
fn a_restored_system_continues_bit_for_bit() {
    // The rod with weak bonds, pulled: its end breaks off, contacts end and form.
    let case = Case::from_toml(
        include_str!("../../data/cases/rod-dem.toml"),
        &[
            "contact.normal_cohesion=600".into(),
            "contact.shear_cohesion=1800".into(),
            "packing.kind=\"irregular\"".into(),
        ],
    )
    .unwrap();
    let packing = generate(&case.region().unwrap().unwrap(), &case.packing_spec().unwrap()).unwrap();
    let mut straight = build_system(&case, &packing).unwrap();
    for _ in 0..700 {
        straight.step();
    }
    let saved = straight.state();
    for _ in 0..700 {
        straight.step();
    }
    let mut resumed = build_system(&case, &packing).unwrap();
    resumed.restore(saved).unwrap();
    for _ in 0..700 {
        resumed.step();
    }
    let (a, b) = (straight.state(), resumed.state());
    assert!(!a.breaks.is_empty(), "the test should break bonds");
    assert_eq!(a, b);
    assert_eq!(
        a.x.iter().map(|p| p.x.to_bits()).collect::<Vec<_>>(),
        b.x.iter().map(|p| p.x.to_bits()).collect::<Vec<_>>()
    );
}

#[test]
fn a_state_of_another_model_is_refused() {
    let rod = include_str!("../../data/cases/rod-dem.toml");
    let a = Case::from_toml(rod, &[]).unwrap();
    let b = Case::from_toml(rod, &["packing.d_ref=0.05".into()]).unwrap();
    let pa = generate(&a.region().unwrap().unwrap(), &a.packing_spec().unwrap()).unwrap();
    let pb = generate(&b.region().unwrap().unwrap(), &b.packing_spec().unwrap()).unwrap();
    let state = build_system(&a, &pa).unwrap().state();
    let err = build_system(&b, &pb).unwrap().restore(state).unwrap_err().to_string();
    assert!(err.contains("other particles"), "{err}");
}

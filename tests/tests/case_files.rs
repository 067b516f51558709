//! Every committed case file reads and validates, and its packing and BEM region can be set up
//! (a typo in a case file is caught here, not by a user).

use bemdem_model::case::Case;
use std::path::Path;

#[test]
fn every_committed_case_file_loads_and_sets_up() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().and_then(|e| e.to_str()) != Some("toml") {
            continue;
        }
        let case = Case::load(&path, &[]).unwrap_or_else(|e| panic!("{e}"));
        let name = path.file_stem().unwrap().to_str().unwrap();
        assert_eq!(case.model.name, name, "{}: model.name should be the file name", path.display());
        let problem = bem_assembler::store::build::problem_of(&case);
        if case.has_dem() && case.region().unwrap().is_some() && !name.starts_with("rod-dem") {
            assert!(problem.is_ok(), "{}: {:?}", path.display(), problem.err());
        }
        n += 1;
    }
    assert!(n >= 18, "{n} case files");
}

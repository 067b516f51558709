//! Sweeps (issue 18): one case run over seeds and parameter values against one operator file,
//! the ensemble the paper reports its results over (mean and envelope, Figs. 10-13).
//!
//! A sweep lives in one folder: `sweep.json` (the [`Plan`]: case, overrides, operator file
//! and every run's overrides), `runs/run-NNNN/` (each run's ordinary output folder, complete or
//! absent: [`crate::output_set`]), `runs/run-NNNN.log` (its stderr), and after
//! [`ensemble::collect`] `ensemble.csv`, `ensemble.h5` and `plots/`. Every run is the command
//! `dem-runner run CASE --out runs/run-NNNN --set ...` ([`Plan::command`]), whichever backend
//! starts it ([`local`], [`slurm`]), so its outputs are those of a single `dem-runner run`.
//! A run is done when its folder holds the output marker; `--resume` starts the others.

pub mod ensemble;
pub mod local;
pub mod slurm;

use crate::output_set::MARKER;
use crate::{Error, Result};
use bemdem_model::case::Case;
use std::path::{Path, PathBuf};

/// The plan file of a sweep folder.
pub const PLAN_FILE: &str = "sweep.json";
/// Value of the plan's `format`.
const PLAN_FORMAT: &str = "bemdem-sweep";

/// One swept key and its values (TOML values as written in `--set`).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Axis {
    /// Dotted case key.
    pub key: String,
    /// Its values, in order.
    pub values: Vec<String>,
}

/// One run of a sweep.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PlannedRun {
    /// Folder name under `runs/`: `run-NNNN`, NNNN its index.
    pub name: String,
    /// The packing seed, when the sweep is over seeds.
    pub seed: Option<u64>,
    /// (key, value) of each axis.
    pub params: Vec<(String, String)>,
    /// Its own operator file (a sweep over a store: runs of other geometries need others).
    #[serde(default)]
    pub operators: Option<PathBuf>,
}

impl PlannedRun {
    /// Its `--set` overrides, after the sweep's own: the axes' values, then the seed.
    pub fn overrides(&self) -> Vec<String> {
        let mut o: Vec<String> = self.params.iter().map(|(k, v)| format!("{k}={v}")).collect();
        if let Some(s) = self.seed {
            o.push(format!("packing.seed={s}"));
        }
        o
    }
}

/// What a sweep runs, as stored in its folder's [`PLAN_FILE`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plan {
    /// Always "bemdem-sweep".
    pub format: String,
    /// The case file (absolute).
    pub case: PathBuf,
    /// Overrides of every run (`--set`), before the run's own.
    pub set: Vec<String>,
    /// The operator file every run reads (absolute); none: each run assembles its own.
    pub operators: Option<PathBuf>,
    /// The swept keys (a product, the first slowest), without the seed.
    pub axes: Vec<Axis>,
    /// The seeds (innermost), empty when not swept.
    pub seeds: Vec<u64>,
    /// Every run, in order.
    pub runs: Vec<PlannedRun>,
}

/// `1..16` (inclusive), `1-4` or `1,2,5`: the seeds of `--seeds`.
pub fn parse_seeds(s: &str) -> std::result::Result<Vec<u64>, String> {
    let bad =
        || format!("--seeds {s}: expected FIRST..LAST (inclusive), FIRST-LAST or a list A,B,C of integers");
    let num = |x: &str| x.trim().parse::<u64>().map_err(|_| bad());
    let range = s.split_once("..").or_else(|| s.split_once('-'));
    let seeds = match range {
        Some((a, b)) => {
            let (a, b) = (num(a)?, num(b.trim_start_matches('='))?);
            if a > b {
                return Err(bad());
            }
            (a..=b).collect()
        }
        None => s.split(',').map(num).collect::<std::result::Result<Vec<_>, _>>()?,
    };
    let mut seen = std::collections::BTreeSet::new();
    if let Some(d) = seeds.iter().find(|&&x| !seen.insert(x)) {
        return Err(format!("--seeds {s}: seed {d} is given twice"));
    }
    Ok(seeds)
}

/// `key=lo:hi:n`: n evenly spaced values from lo to hi inclusive (`--grid`).
pub fn parse_grid(s: &str) -> std::result::Result<Axis, String> {
    let bad = |why: &str| format!("--grid {s}: {why} (expected KEY=LO:HI:N, e.g. contact.f_e=8:12:5)");
    let (key, spec) = s.split_once('=').ok_or_else(|| bad("no ="))?;
    let parts: Vec<&str> = spec.split(':').collect();
    let [lo, hi, n] = parts[..] else { return Err(bad("three fields LO:HI:N")) };
    let num = |x: &str| {
        x.trim().parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| bad("LO and HI are numbers"))
    };
    let (lo, hi) = (num(lo)?, num(hi)?);
    let n: usize =
        n.trim().parse().ok().filter(|&n| n >= 1).ok_or_else(|| bad("N is a whole number of at least 1"))?;
    if n == 1 && lo != hi {
        return Err(bad("N = 1 needs LO = HI"));
    }
    let values = (0..n)
        .map(|i| if n == 1 { lo } else { lo + (hi - lo) * i as f64 / (n - 1) as f64 })
        .map(|v| format!("{v:?}"))
        .collect();
    Ok(Axis { key: key.trim().to_owned(), values })
}

/// `key=a,b,c`: the listed values (`--values`), TOML as in `--set` (strings quoted).
pub fn parse_values(s: &str) -> std::result::Result<Axis, String> {
    let (key, list) = s.split_once('=').ok_or_else(|| format!("--values {s}: expected KEY=A,B,C"))?;
    let values: Vec<String> =
        list.split(',').map(|v| v.trim().to_owned()).filter(|v| !v.is_empty()).collect();
    if values.is_empty() {
        return Err(format!("--values {s}: no values"));
    }
    Ok(Axis { key: key.trim().to_owned(), values })
}

impl Plan {
    /// The plan of `case` with the sweep's `set`, over the product of `axes` and `seeds`.
    /// Every run's case is read (and validated) here, so that a bad key or value stops the
    /// sweep before anything runs, naming the run.
    pub fn new(
        case: &Path,
        set: &[String],
        operators: Option<&Path>,
        axes: Vec<Axis>,
        seeds: Vec<u64>,
    ) -> Result<Self> {
        let abs = |p: &Path, key: &str| {
            std::path::absolute(p).map_err(|e| Error::case(key, format!("{}: {e}", p.display())))
        };
        let case = abs(case, "CASE")?;
        let operators = operators.map(|p| abs(p, "--operators")).transpose()?;
        let mut keys = std::collections::BTreeSet::new();
        for a in &axes {
            if !keys.insert(a.key.as_str()) {
                return Err(Error::case(&a.key, "is swept twice"));
            }
            if a.key == "packing.seed" && !seeds.is_empty() {
                return Err(Error::case("packing.seed", "is swept by --seeds already"));
            }
        }
        let mut combos: Vec<Vec<(String, String)>> = vec![vec![]];
        for a in &axes {
            combos = combos
                .into_iter()
                .flat_map(|c| {
                    a.values.iter().map(move |v| {
                        let mut c = c.clone();
                        c.push((a.key.clone(), v.clone()));
                        c
                    })
                })
                .collect();
        }
        let seed_list: Vec<Option<u64>> =
            if seeds.is_empty() { vec![None] } else { seeds.iter().map(|&s| Some(s)).collect() };
        let mut runs = vec![];
        for params in &combos {
            for &seed in &seed_list {
                let name = format!("run-{:04}", runs.len());
                runs.push(PlannedRun { name, seed, params: params.clone(), operators: None });
            }
        }
        let plan = Self { format: PLAN_FORMAT.into(), case, set: set.to_vec(), operators, axes, seeds, runs };
        for r in &plan.runs {
            plan.case_of(r)?;
        }
        Ok(plan)
    }

    /// The case of run `r`, read with the sweep's and the run's overrides.
    pub fn case_of(&self, r: &PlannedRun) -> Result<Case> {
        let mut set = self.set.clone();
        set.extend(r.overrides());
        Case::load(&self.case, &set)
            .map_err(|e| Error::case(&r.name, format!("({}): {e}", r.overrides().join(" "))))
    }

    /// The arguments of `dem-runner` that make run `r` in sweep folder `dir` with `threads`.
    pub fn command(&self, dir: &Path, r: &PlannedRun, threads: usize) -> Vec<String> {
        let mut args = vec!["run".to_owned(), self.case.display().to_string()];
        args.extend(["--out".to_owned(), run_dir(dir, r).display().to_string()]);
        if let Some(o) = r.operators.as_ref().or(self.operators.as_ref()) {
            args.extend(["--operators".to_owned(), o.display().to_string()]);
        }
        for s in self.set.iter().cloned().chain(r.overrides()) {
            args.extend(["--set".to_owned(), s]);
        }
        args.extend(["--threads".to_owned(), threads.to_string()]);
        args
    }

    /// Gives every run with a BEM region the operator file of its geometry from the store
    /// `store`, built there when it is missing (once per geometry: a sweep over `packing.d_ref`
    /// needs one file per size). `say` gets what is built.
    pub fn use_store(&mut self, store: &Path, say: &dyn Fn(&str)) -> Result<()> {
        use bem_assembler::store::build::{Destination, build_operators, problem_of};
        let store = std::path::absolute(store)
            .map_err(|e| Error::case("--store", format!("{}: {e}", store.display())))?;
        let mut built: std::collections::BTreeMap<String, PathBuf> = Default::default();
        for k in 0..self.runs.len() {
            let case = self.case_of(&self.runs[k])?;
            if !case.has_bem() {
                continue;
            }
            let (_, _, id) = problem_of(&case)?;
            let path = match built.get(&id) {
                Some(p) => p.clone(),
                None => {
                    say(&format!("{}: operators {id}", self.runs[k].name));
                    let limits = bemdem_model::limits::Limits::for_this_machine();
                    let want = bem_assembler::operators::Wanted { g_and_h: false };
                    let b = build_operators(
                        &case,
                        Destination::Store(&store),
                        false,
                        want,
                        &limits,
                        say,
                        &|_, _| {},
                    )?;
                    built.insert(id, b.path.clone());
                    b.path
                }
            };
            self.runs[k].operators = Some(path);
        }
        Ok(())
    }

    /// Writes the plan into a new sweep folder `dir`; a folder that holds a sweep already
    /// is refused (continue it with `--resume`).
    pub fn create(&self, dir: &Path) -> Result<()> {
        let file = dir.join(PLAN_FILE);
        if file.exists() {
            return Err(Error::case(
                "--out",
                format!(
                    "{} holds a sweep already: continue it with --resume {0}, or choose another --out",
                    dir.display()
                ),
            ));
        }
        std::fs::create_dir_all(dir.join("runs")).map_err(|source| Error::Io {
            path: dir.to_path_buf(),
            what: "creating the sweep folder".into(),
            source,
        })?;
        let text = serde_json::to_string_pretty(self).expect("a plan serialises");
        bemdem_model::files::write_atomic(&file, text.as_bytes()).map_err(|source| Error::Io {
            path: file.clone(),
            what: "writing".into(),
            source,
        })
    }

    /// The plan of the sweep folder `dir`.
    pub fn load(dir: &Path) -> Result<Self> {
        let file = dir.join(PLAN_FILE);
        let text = std::fs::read_to_string(&file).map_err(|e| {
            Error::case("--resume", format!("{}: {e} (is {} a sweep folder?)", file.display(), dir.display()))
        })?;
        let plan: Plan = serde_json::from_str(&text)
            .map_err(|e| Error::case("--resume", format!("{}: {e}", file.display())))?;
        if plan.format != PLAN_FORMAT {
            return Err(Error::case("--resume", format!("{}: not a bemdem sweep plan", file.display())));
        }
        Ok(plan)
    }

    /// The runs whose output folder is not complete yet.
    pub fn pending(&self, dir: &Path) -> Vec<&PlannedRun> {
        self.runs.iter().filter(|r| !is_done(dir, r)).collect()
    }
}

/// The output folder of run `r` in sweep folder `dir`.
pub fn run_dir(dir: &Path, r: &PlannedRun) -> PathBuf {
    dir.join("runs").join(&r.name)
}

/// The stderr of run `r`.
pub fn run_log(dir: &Path, r: &PlannedRun) -> PathBuf {
    dir.join("runs").join(format!("{}.log", r.name))
}

/// Whether run `r` has its complete output folder.
pub fn is_done(dir: &Path, r: &PlannedRun) -> bool {
    run_dir(dir, r).join(MARKER).is_file()
}

/// The last `lines` lines of a log, for a failure message.
pub fn log_tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let all: Vec<&str> = text.lines().filter(|l| !l.trim().is_empty()).collect();
    all[all.len().saturating_sub(lines)..].join(" | ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_grids_and_values_parse_as_documented() {
        assert_eq!(parse_seeds("1..4"), Ok(vec![1, 2, 3, 4]));
        assert_eq!(parse_seeds("5-7"), Ok(vec![5, 6, 7]));
        assert_eq!(parse_seeds("3,1,9"), Ok(vec![3, 1, 9]));
        assert!(parse_seeds("4..1").is_err() && parse_seeds("a").is_err());
        assert!(parse_seeds("1,2,1").unwrap_err().contains("seed 1 is given twice"));
        let g = parse_grid("contact.f_e=8:12:5").unwrap();
        assert_eq!(
            (g.key.as_str(), g.values.clone()),
            (
                "contact.f_e",
                vec!["8.0", "9.0", "10.0", "11.0", "12.0"].into_iter().map(String::from).collect()
            )
        );
        assert!(parse_grid("contact.f_e=8:12").unwrap_err().contains("LO:HI:N"));
        assert!(parse_grid("contact.f_e=8:x:3").is_err() && parse_grid("k=1:2:0").is_err());
        let v = parse_values("bem.cq=\"bdf2\",\"radau2\"").unwrap();
        assert_eq!(v.values, vec!["\"bdf2\"", "\"radau2\""]);
    }

    #[test]
    fn a_plan_is_the_product_of_its_axes_and_seeds_and_refuses_bad_values_by_run() {
        let case = Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/cases/cavity-coupled-20cm.toml");
        let axes =
            vec![parse_values("contact.f_e=9,11").unwrap(), parse_values("contact.eta=0.5,1").unwrap()];
        let plan = Plan::new(&case, &[], None, axes, vec![1, 2, 3]).unwrap();
        assert_eq!(plan.runs.len(), 12);
        assert_eq!(plan.runs[4].overrides(), vec!["contact.f_e=9", "contact.eta=1", "packing.seed=2"]);
        assert_eq!(plan.runs[11].name, "run-0011");
        let e = Plan::new(&case, &[], None, vec![parse_values("contact.f_e=9,-1").unwrap()], vec![])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("run-0001: (contact.f_e=-1)") && e.contains("contact.f_e"), "{e}");
        let e = Plan::new(&case, &[], None, vec![parse_values("packing.seed=1,2").unwrap()], vec![1])
            .unwrap_err()
            .to_string();
        assert!(e.contains("swept by --seeds"), "{e}");
    }
}

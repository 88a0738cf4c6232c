// The sample recording's trials, named once for every program that reads
// them: `include!`d by the system tests (`tests/src/lib.rs`) and by the
// build script of the M7 vectors (`m7/build.rs`). Each is `<name>.csv.gz`
// beside this file; `README.md` says what each did.

/// The trials recorded as calibrated, each with reference forces: contact
/// at four depths, translation, rotation.
pub const TRIALS: [&str; 13] = [
    "contact_d0.5",
    "contact_d1.0",
    "contact_d1.5",
    "contact_d2.0",
    "trans_1",
    "trans_2",
    "trans_3",
    "trans_4",
    "trans_5",
    "trans_6",
    "rot_1",
    "rot_2",
    "rot_3",
];

/// A contact trial repeated with every sensor 2 kPa above its calibrated
/// ambient (weather): what zeroing at start-up is for.
pub const DRIFT_TRIAL: &str = "drift_d1.0";

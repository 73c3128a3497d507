//! Geometrical families (PHYSICS.md 6): maximal runs of consecutive accepted
//! states of one trajectory with identical contact networks.

use super::Trajectory;

/// One family.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Family {
    /// 1-based number along the trajectory (1 is the family at onset).
    pub number: usize,
    /// Indices into `Trajectory::states`.
    pub states: Vec<usize>,
    /// Lowest and highest pressure of its states.
    pub pressure_min: f64,
    /// Highest pressure.
    pub pressure_max: f64,
    /// `N_c` (the same for every state of the family).
    pub n_contacts: u32,
    /// `N_c - N_c^0`.
    pub excess_contacts: i32,
}

impl Family {
    /// Number of states.
    #[must_use]
    pub fn len(&self) -> usize {
        self.states.len()
    }

    /// Whether it has no state (never, for a segmented trajectory).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.states.is_empty()
    }

    /// Isostatic (`N_c = N_c^0`).
    #[must_use]
    pub fn is_isostatic(&self) -> bool {
        self.excess_contacts == 0
    }
}

/// Segments a trajectory into its families.
#[must_use]
pub fn families(t: &Trajectory) -> Vec<Family> {
    let mut out: Vec<Family> = Vec::new();
    for (k, s) in t.states.iter().enumerate() {
        match out.last_mut() {
            Some(f) if t.states[*f.states.last().unwrap_or(&k)].network == s.network => {
                f.states.push(k);
                f.pressure_min = f.pressure_min.min(s.pressure);
                f.pressure_max = f.pressure_max.max(s.pressure);
            }
            _ => out.push(Family {
                number: out.len() + 1,
                states: vec![k],
                pressure_min: s.pressure,
                pressure_max: s.pressure,
                n_contacts: s.n_contacts,
                excess_contacts: s.excess_contacts,
            }),
        }
    }
    out
}

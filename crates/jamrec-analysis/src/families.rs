//! Geometrical families (PHYSICS.md 6), from event to event: a family is a
//! maximal stretch of the compression path with one contact network. It
//! runs from the upper end of the change that opens it (or from the first
//! ladder state of the trajectory) to the lower end of the change that
//! closes it (or to the last ladder state), and holds every ladder state in
//! between. Its *members* are those ladder states and those change ends, so
//! a family between two changes of one ladder interval (no ladder state
//! inside) appears too, with the two change ends as its members.
//!
//! # The path
//!
//! The path is read from the recording alone: the accepted ladder states in
//! ladder order, and after each ladder state the bracketed changes that lie
//! above it (`from_state_index`), in recorded order, each as its lower end
//! then its upper end (the Newton protocol brackets every change of an
//! interval from the previous change's upper end, so this is the order of
//! compression).
//!
//! # Where a family ends
//!
//! - At a recorded change whose two ends have different networks (every
//!   recorded change): the lower end closes one family, the upper end opens
//!   the next. A change whose end is missing from the recording still cuts
//!   there (its end is then no member).
//! - Between two consecutive members with different networks and no
//!   recorded change between them (a run with `--no-brackets`, an interval
//!   whose brackets were truncated, a ladder state whose moduli were lost):
//!   the family is then closed (opened) by no recorded change.
//! - Unjammed members (`P = 0` or no backbone: after a collapse until the
//!   re-jamming) belong to no family; the stretch is skipped and the next
//!   jammed member opens a new family.
//!
//! # Samples
//!
//! States sampled inside the families (`jamrec run --family-samples`, phase
//! FAMILY) are members too: each joins the family whose range of phi holds
//! it strictly and whose network it has, in phi order among the members.
//! They are recorded after the change that closes their family, so they
//! take no part in cutting the path.

use super::Trajectory;
use crate::trajectory::{End, StatePoint};

/// One member of a family: a ladder state or a change end.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Member {
    /// A ladder state: an index into `Trajectory::states`.
    State(usize),
    /// The lower end of change `k` (an index into `Trajectory::changes`):
    /// the last state of the family it closes.
    Lower(usize),
    /// The upper end of change `k`: the first state of the family it opens.
    Upper(usize),
    /// A state sampled inside the family: an index into
    /// `Trajectory::samples`.
    Sample(usize),
}

impl Member {
    /// Whether it is a change end (not a ladder state).
    #[must_use]
    pub fn is_change_end(self) -> bool {
        matches!(self, Self::Lower(_) | Self::Upper(_))
    }
}

/// One family.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Family {
    /// 1-based number along the trajectory (1 is the family at onset);
    /// unjammed stretches get no number.
    pub number: usize,
    /// Its ladder states: indices into `Trajectory::states`, in ladder order
    /// (empty for a family that lies between two changes of one interval).
    pub states: Vec<usize>,
    /// Every member in path order: the opening change's upper end, the
    /// ladder states, the closing change's lower end.
    pub members: Vec<Member>,
    /// The change whose upper end opens it (an index into
    /// `Trajectory::changes`, the same as into `RunAnalysis::changes`);
    /// `None` when it starts at the first ladder state, or after a network
    /// change or an unjammed stretch that no recorded change brackets.
    pub opened_by: Option<usize>,
    /// The change whose lower end closes it; `None` when it ends at the last
    /// ladder state or at an unbracketed network change.
    pub closed_by: Option<usize>,
    /// Lowest pressure over all its members (ladder states and change ends).
    pub pressure_min: f64,
    /// Highest pressure over all its members.
    pub pressure_max: f64,
    /// Lowest packing fraction over all its members.
    pub phi_min: f64,
    /// Highest packing fraction over all its members.
    pub phi_max: f64,
    /// `N_c` (the same for every member of the family).
    pub n_contacts: u32,
    /// `N_c - N_c^0`.
    pub excess_contacts: i32,
}

impl Family {
    /// Number of members (ladder states and change ends).
    #[must_use]
    pub fn len(&self) -> usize {
        self.members.len()
    }

    /// Whether it has no member (never, for a segmented trajectory).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.members.is_empty()
    }

    /// Number of members that are change ends (0, 1 or 2).
    #[must_use]
    pub fn n_change_ends(&self) -> usize {
        self.members.iter().filter(|m| m.is_change_end()).count()
    }

    /// Isostatic (`N_c = N_c^0`).
    #[must_use]
    pub fn is_isostatic(&self) -> bool {
        self.excess_contacts == 0
    }

    /// Its members' states (ladder states and change ends) in path order,
    /// with their recorded moduli.
    #[must_use]
    pub fn points(&self, t: &Trajectory) -> Vec<StatePoint> {
        self.members
            .iter()
            .filter_map(|&m| member_point(t, m))
            .collect()
    }
}

/// The recorded state of a member.
#[must_use]
pub fn member_point(t: &Trajectory, m: Member) -> Option<StatePoint> {
    match m {
        Member::State(k) => t.states.get(k).cloned(),
        Member::Lower(k) => t.change_end(k, End::Lower),
        Member::Upper(k) => t.change_end(k, End::Upper),
        Member::Sample(k) => t.samples.get(k).cloned(),
    }
}

/// The packing fraction of a member's recorded state (no clone of it).
fn member_phi(t: &Trajectory, m: Member) -> Option<f64> {
    match m {
        Member::State(k) => t.states.get(k).map(|s| s.phi),
        Member::Lower(k) => t.changes.get(k)?.lower.as_ref().map(|s| s.phi),
        Member::Upper(k) => t.changes.get(k)?.upper.as_ref().map(|s| s.phi),
        Member::Sample(k) => t.samples.get(k).map(|s| s.phi),
    }
}

/// One step of the path: a ladder state, or a change with its two ends.
enum Step {
    State(usize),
    Change(usize),
}

/// The path: ladder states in order, each followed by the changes above it
/// in recorded order (a change whose ladder state is missing goes after the
/// last ladder state below it).
fn path(t: &Trajectory) -> Vec<Step> {
    let mut keyed: Vec<((u64, u8, usize), Step)> = t
        .states
        .iter()
        .enumerate()
        .map(|(k, s)| ((s.index, 0, k), Step::State(k)))
        .chain(
            t.changes
                .iter()
                .enumerate()
                .map(|(k, c)| ((c.from_state_index, 1, k), Step::Change(k))),
        )
        .collect();
    keyed.sort_by_key(|(key, _)| *key);
    keyed.into_iter().map(|(_, s)| s).collect()
}

/// The family being built, with the network of its members.
struct Open {
    family: Family,
    network: Vec<(u32, u32)>,
}

/// The segmentation so far.
#[derive(Default)]
struct Builder {
    out: Vec<Family>,
    open: Option<Open>,
    /// The change that opens the next family, right after a cut at it.
    opening: Option<usize>,
}

impl Builder {
    /// Closes the open family, by change `by` (`None`: by no recorded
    /// change).
    fn close(&mut self, by: Option<usize>) {
        if let Some(mut o) = self.open.take() {
            o.family.closed_by = by;
            self.out.push(o.family);
        }
    }

    /// Cuts at change `k`: the open family ends, the next one is opened by `k`.
    fn cut(&mut self, k: usize) {
        self.close(Some(k));
        self.opening = Some(k);
    }

    /// The next member along the path.
    fn add(&mut self, m: Member, s: StatePoint) {
        if !s.is_jammed() {
            self.close(None);
            self.opening = None;
            return;
        }
        match &mut self.open {
            Some(o) if o.network == s.network => {
                let f = &mut o.family;
                f.members.push(m);
                if let Member::State(k) = m {
                    f.states.push(k);
                }
                f.pressure_min = f.pressure_min.min(s.pressure);
                f.pressure_max = f.pressure_max.max(s.pressure);
                f.phi_min = f.phi_min.min(s.phi);
                f.phi_max = f.phi_max.max(s.phi);
            }
            _ => {
                // A network change that no recorded change brackets closes
                // the open family by no change.
                self.close(None);
                self.open = Some(Open {
                    family: Family {
                        number: self.out.len() + 1,
                        states: match m {
                            Member::State(k) => vec![k],
                            _ => Vec::new(),
                        },
                        members: vec![m],
                        opened_by: self.opening,
                        closed_by: None,
                        pressure_min: s.pressure,
                        pressure_max: s.pressure,
                        phi_min: s.phi,
                        phi_max: s.phi,
                        n_contacts: s.n_contacts,
                        excess_contacts: s.excess_contacts,
                    },
                    network: s.network,
                });
            }
        }
        self.opening = None;
    }
}

/// Segments a trajectory into its families (module docs).
#[must_use]
pub fn families(t: &Trajectory) -> Vec<Family> {
    let mut b = Builder::default();
    for step in path(t) {
        match step {
            Step::State(k) => b.add(Member::State(k), t.states[k].clone()),
            Step::Change(k) => {
                let lower = t.change_end(k, End::Lower);
                let upper = t.change_end(k, End::Upper);
                // A recorded change between two equal jammed networks is no
                // network change: the family goes on through both ends.
                let cuts = match (&lower, &upper) {
                    (Some(l), Some(u)) => l.network != u.network || !l.is_jammed(),
                    _ => true,
                };
                if let Some(l) = lower {
                    b.add(Member::Lower(k), l);
                }
                if cuts {
                    b.cut(k);
                }
                if let Some(u) = upper {
                    b.add(Member::Upper(k), u);
                }
            }
        }
    }
    b.close(None);
    let mut out = b.out;
    // Each family's network, once (a member's state is a clone).
    let networks: Vec<Option<Vec<(u32, u32)>>> = out
        .iter()
        .map(|f| {
            f.members
                .first()
                .and_then(|&m| member_point(t, m))
                .map(|p| p.network)
        })
        .collect();
    for (k, s) in t.samples.iter().enumerate() {
        if !s.is_jammed() {
            continue;
        }
        let home = (0..out.len()).find(|&i| {
            out[i].phi_min < s.phi
                && s.phi < out[i].phi_max
                && networks[i].as_ref() == Some(&s.network)
        });
        if let Some(f) = home.map(|i| &mut out[i]) {
            let at = f
                .members
                .iter()
                .position(|&m| member_phi(t, m).is_some_and(|phi| phi > s.phi))
                .unwrap_or(f.members.len());
            f.members.insert(at, Member::Sample(k));
            f.pressure_min = f.pressure_min.min(s.pressure);
            f.pressure_max = f.pressure_max.max(s.pressure);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg;

    const NET_A: &[(u32, u32)] = &[(0, 1), (0, 2), (1, 2)];
    const NET_B: &[(u32, u32)] = &[(0, 1), (0, 2), (1, 2), (2, 3)];
    const NET_C: &[(u32, u32)] = &[(0, 1), (0, 2), (1, 2), (1, 3), (2, 3)];
    const NET_D: &[(u32, u32)] = &[(0, 1), (0, 2), (1, 3), (2, 3)];

    fn packing(p: f64, phi: f64, net: &[(u32, u32)], excess: i32) -> msg::PackingState {
        msg::PackingState {
            phase: msg::Phase::Bracket as i32,
            pressure: p,
            phi,
            contact_i: net.iter().map(|x| x.0).collect(),
            contact_j: net.iter().map(|x| x.1).collect(),
            n_contacts: net.len() as u32,
            excess_contacts: excess,
            ..Default::default()
        }
    }

    fn ladder(index: u64, p: f64, phi: f64, net: &[(u32, u32)], excess: i32) -> StatePoint {
        let mut s = StatePoint::of(
            &packing(p, phi, net, excess),
            Some(&msg::Moduli {
                g: 0.1,
                g_affine: 0.2,
                g_nonaffine: 0.1,
                bulk: 0.3,
                ..Default::default()
            }),
        );
        s.index = index;
        s.target = p;
        s
    }

    /// A change above ladder state `from` between `lo` and `up`.
    fn change(
        index: u64,
        from: u64,
        lo: msg::PackingState,
        up: msg::PackingState,
    ) -> msg::ContactChange {
        let g = |g: f64| msg::Moduli {
            g,
            ..Default::default()
        };
        msg::ContactChange {
            change_index: index,
            from_state_index: from,
            to_state_index: from + 1,
            lower: Some(lo),
            upper: Some(up),
            lower_moduli: Some(g(0.1)),
            upper_moduli: Some(g(0.2)),
            ..Default::default()
        }
    }

    fn trajectory(states: Vec<StatePoint>, changes: Vec<msg::ContactChange>) -> Trajectory {
        Trajectory {
            header: msg::RunHeader {
                alpha: 2.0,
                dim: 2,
                n: 4,
                ..Default::default()
            },
            states,
            changes,
            samples: Vec::new(),
            complete: true,
        }
    }

    /// Ladder states 0, 1 (network A), 2 (network C); between 1 and 2 two
    /// changes, A -> B and B -> C: the family of network B holds no ladder
    /// state, only the upper end of change 0 and the lower end of change 1.
    /// Then a collapse and a re-jamming between ladder states 2 and 3, and
    /// a family of network D that holds ladder state 3 (the last).
    #[test]
    fn a_family_between_two_changes_of_one_interval_is_found_with_its_ends() {
        let states = vec![
            ladder(0, 1e-6, 0.840, NET_A, 0),
            ladder(1, 2e-6, 0.841, NET_A, 0),
            ladder(2, 4e-6, 0.844, NET_C, 2),
            ladder(3, 8e-6, 0.850, NET_D, 0),
        ];
        let changes = vec![
            change(
                0,
                1,
                packing(2.5e-6, 0.8420, NET_A, 0),
                packing(2.5e-6, 0.8420, NET_B, 1),
            ),
            change(
                1,
                1,
                packing(3.0e-6, 0.8430, NET_B, 1),
                packing(3.0e-6, 0.8430, NET_C, 2),
            ),
            // Collapse: the upper end is unjammed.
            change(
                2,
                2,
                packing(5e-6, 0.845, NET_C, 2),
                packing(0.0, 0.846, &[], 0),
            ),
            // Re-jamming.
            change(
                3,
                2,
                packing(0.0, 0.847, &[], 0),
                packing(1e-8, 0.848, NET_D, 0),
            ),
        ];
        let t = trajectory(states, changes);
        let f = families(&t);
        let got: Vec<_> = f
            .iter()
            .map(|f| {
                (
                    f.number,
                    f.opened_by,
                    f.closed_by,
                    f.states.clone(),
                    f.members.clone(),
                )
            })
            .collect();
        use Member::{Lower, State, Upper};
        assert_eq!(
            got,
            vec![
                (
                    1,
                    None,
                    Some(0),
                    vec![0, 1],
                    vec![State(0), State(1), Lower(0)]
                ),
                (2, Some(0), Some(1), vec![], vec![Upper(0), Lower(1)]),
                (
                    3,
                    Some(1),
                    Some(2),
                    vec![2],
                    vec![Upper(1), State(2), Lower(2)]
                ),
                (4, Some(3), None, vec![3], vec![Upper(3), State(3)]),
            ]
        );
        // P and phi over all members; N_c and the excess of the network.
        assert_eq!((f[0].pressure_min, f[0].pressure_max), (1e-6, 2.5e-6));
        assert_eq!((f[0].phi_min, f[0].phi_max), (0.840, 0.8420));
        assert_eq!((f[1].pressure_min, f[1].pressure_max), (2.5e-6, 3.0e-6));
        assert_eq!((f[1].phi_min, f[1].phi_max), (0.8420, 0.8430));
        assert_eq!((f[1].n_contacts, f[1].excess_contacts), (4, 1));
        assert_eq!((f[2].pressure_min, f[2].pressure_max), (3.0e-6, 5e-6));
        assert_eq!((f[3].pressure_min, f[3].pressure_max), (1e-8, 8e-6));
        assert_eq!(
            f.iter().map(Family::is_isostatic).collect::<Vec<_>>(),
            vec![true, false, false, true]
        );
        assert_eq!(
            f.iter().map(Family::n_change_ends).collect::<Vec<_>>(),
            vec![1, 2, 2, 1]
        );
        // The interior family's points are the two ends, with their moduli.
        let pts = f[1].points(&t);
        assert_eq!(
            pts.iter().map(|p| (p.pressure, p.g)).collect::<Vec<_>>(),
            vec![(2.5e-6, 0.2), (3.0e-6, 0.1)]
        );
    }

    /// Without recorded changes (`--no-brackets`) the ladder states are cut
    /// where their networks differ, by no change; a ladder state at P = 0
    /// belongs to no family; a network that comes back after another is a
    /// new family.
    #[test]
    fn without_brackets_the_ladder_states_are_cut_by_their_networks() {
        let states = vec![
            ladder(0, 1e-6, 0.840, NET_A, 0),
            ladder(1, 2e-6, 0.841, NET_B, 1),
            ladder(2, 4e-6, 0.842, NET_A, 0),
            ladder(3, 0.0, 0.843, &[], 0),
            ladder(4, 8e-6, 0.844, NET_A, 0),
            ladder(5, 9e-6, 0.845, NET_A, 0),
        ];
        let f = families(&trajectory(states, Vec::new()));
        assert_eq!(
            f.iter()
                .map(|f| (f.number, f.states.clone(), f.opened_by, f.closed_by))
                .collect::<Vec<_>>(),
            vec![
                (1, vec![0], None, None),
                (2, vec![1], None, None),
                (3, vec![2], None, None),
                (4, vec![4, 5], None, None),
            ]
        );
    }
}

//! GRAPE clustering of the leaders (Section II-C of the paper, after Jang et al. 2018): each
//! leader runs Algorithm 1, a local decision over the utility of eq. (3) and a local consensus
//! on the (σ, τ) header, until all agree on a Nash-stable partition (Definition 1) whose
//! aggregate utility (eq. 4) is within the bound of Theorem 1 (eq. 6) of the optimum.
//!
//! | module | idea |
//! | --- | --- |
//! | [`partition`] | Π as one `u16` per leader slot, with cached cluster sizes |
//! | [`utility`] | the clustering problem and its utility: eq. (3), or the GRAPE demo's logarithmic reward |
//! | [`consensus`] | one leader's state machine (Algorithm 1) |
//! | [`stability`] | Nash stability, J, Theorem 1's bound, brute-force J* |
//! | [`synchronous`] | all leaders in lockstep rounds, in one process |

pub mod consensus;
pub mod partition;
pub mod stability;
pub mod synchronous;
pub mod utility;

pub use consensus::{EvolutionCount, GrapeState};
pub use partition::{Partition, PartitionError};
pub use stability::{
    BRUTE_FORCE_LIMIT, RELATIVE_TOLERANCE, aggregate_utility, brute_force_optimum, is_nash_stable,
    suboptimality_bound, suboptimality_loss,
};
pub use synchronous::{GrapeOutcome, RunError, run_synchronous};
pub use utility::{ClusteringProblem, LeaderWeights, ProblemError, UtilityModel};

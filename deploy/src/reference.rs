//! The in-process reference: every robot's agent and the world in one process, connected by the
//! in-memory transport and the same link model as the processes. It is the baseline that a
//! lockstep run through processes must reproduce exactly, and the baseline of the runtime's cost.

use broker_free_net::localization::{Localization, SpatialGrid};
use broker_free_net::message::ControlMsg;
use broker_free_net::transport::{MemoryEndpoint, MemoryError, MemoryNetwork};
use corral_agent::runner::{AgentRunner, RunnerError};

use crate::scenario::RunPlan;

/// All robots of a run, stepped in id order inside this process.
pub struct InProcessTeam {
    runners: Vec<AgentRunner<MemoryEndpoint>>,
    grid: SpatialGrid,
    cell: f64,
}

impl InProcessTeam {
    /// One agent per robot of `plan`, wired through an in-memory network.
    pub fn new(plan: &RunPlan) -> Result<Self, RunnerError> {
        let network = MemoryNetwork::new(plan.bodies.len());
        let mut runners = Vec::with_capacity(plan.agents.len());
        for config in &plan.agents {
            runners.push(AgentRunner::new(
                config.clone(),
                network.endpoint(config.id),
            )?);
        }
        let cell = plan.scenario.agent.avoidance.d_c;
        Ok(InProcessTeam {
            runners,
            grid: SpatialGrid::default(),
            cell,
        })
    }
}

impl corral_world::simulation::Robots for InProcessTeam {
    type Error = MemoryError;

    fn answer(
        &mut self,
        loc: &Localization,
        answers: &mut [Option<ControlMsg>],
    ) -> Result<(), MemoryError> {
        self.grid.rebuild(&loc.positions, self.cell);
        for (id, runner) in self.runners.iter_mut().enumerate() {
            if !loc.stopped[id] {
                answers[id] = Some(runner.step(loc, &self.grid)?);
            }
        }
        Ok(())
    }
}

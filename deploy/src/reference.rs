//! The in-process reference: every robot's agent and the world in one process, connected by the
//! in-memory transport and the same link model as the processes. It is the baseline that a
//! lockstep run through processes must reproduce exactly, and the baseline of the runtime's cost.

use broker_free_net::localization::{Localization, SpatialGrid};
use broker_free_net::message::ControlMsg;
use broker_free_net::transport::{MemoryEndpoint, MemoryError, MemoryNetwork};
use corral_agent::config::AgentConfig;
use corral_agent::runner::{AgentRunner, RunnerError};

use crate::scenario::RunPlan;

/// All robots of a run, stepped in id order inside this process.
pub struct InProcessTeam {
    configs: Vec<AgentConfig>,
    network: MemoryNetwork,
    /// Each robot's running agent; `None` before it joins and after it is killed.
    runners: Vec<Option<AgentRunner<MemoryEndpoint>>>,
    grid: SpatialGrid,
    cell: f64,
}

impl InProcessTeam {
    /// One agent per robot of `plan` present at the start, wired through an in-memory network.
    pub fn new(plan: &RunPlan) -> Result<Self, RunnerError> {
        let mut team = InProcessTeam {
            configs: plan.agents.clone(),
            network: MemoryNetwork::new(plan.bodies.len()),
            runners: (0..plan.agents.len()).map(|_| None).collect(),
            grid: SpatialGrid::default(),
            cell: plan.scenario.agent.avoidance.d_c,
        };
        for (id, body) in plan.bodies.iter().enumerate() {
            if !body.joins_later {
                team.start(id)?;
            }
        }
        Ok(team)
    }

    /// Starts robot `id`'s agent with fresh state (a join, or a restart after a kill).
    pub fn start(&mut self, id: usize) -> Result<(), RunnerError> {
        if let (Some(slot), Some(config)) = (self.runners.get_mut(id), self.configs.get(id)) {
            let endpoint = self.network.endpoint(config.id);
            *slot = Some(AgentRunner::new(config.clone(), endpoint)?);
        }
        Ok(())
    }

    /// Ends robot `id`'s agent, as a SIGKILL ends its process.
    pub fn kill(&mut self, id: usize) {
        if let Some(slot) = self.runners.get_mut(id) {
            *slot = None;
            self.network.forget(id as u32);
        }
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
            if let (Some(runner), false) = (runner, loc.stopped[id]) {
                answers[id] = Some(runner.step(loc, &self.grid)?);
            }
        }
        // What the robots sent this tick reaches its receivers at the next.
        self.network.deliver();
        Ok(())
    }
}

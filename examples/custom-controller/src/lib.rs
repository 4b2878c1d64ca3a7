//! A knee damper: a controller agent written outside iziman, on its public SDK only.
//!
//! For each frame it commands the knees it claims to move only part of the way from the
//! committed pose (the memory particle) toward where the joint swarms want them, so the knee's
//! flexion changes more smoothly. Given a rank above the swarms it wins wherever the two disagree
//! by more than the arbitration tolerance; when the stability agent vetoes its posture, the
//! swarms' value is tried next.

use iziman::sdk::{AgentError, Commands, Controller, Joint, Model, Request, coords_of};

/// The damper.
#[derive(Debug, Clone)]
pub struct KneeDamper {
    model: Model,
    /// Share of the swarms' proposed knee motion it lets through, 0 to 1.
    pub blend: f64,
}

impl KneeDamper {
    /// A damper for this model.
    pub fn new(model: Model, blend: f64) -> Self {
        Self { model, blend: blend.clamp(0.0, 1.0) }
    }
}

impl Controller for KneeDamper {
    fn command(&mut self, req: &Request) -> Result<Commands, AgentError> {
        let mut out = Commands::none();
        // Only knees, only those searched in this frame (the others follow by closure).
        for j in req.claims.joints() {
            if j.joint != Joint::Knee || !req.active.contains(j) {
                continue;
            }
            let memory = coords_of(&self.model.walker, &req.task.memory, j);
            let want = req.swarm[j.index()];
            out.set(j, [memory[0] + self.blend * (want[0] - memory[0]), want[1]]);
        }
        Ok(out)
    }
}

//! Reinforcement learning: the MLP policy and its genome layout, the learner's network
//! kernels and Adam, TD3, the replay buffer, packed transitions, and portable normal
//! draws.

pub mod nn;
pub mod normal;
pub mod policy;
pub mod replay;
pub mod td3;
pub mod transition;

//! Analysis of policy populations (thesis Chapter 4 and Section 6.4.2): behavioural
//! distances between samples of episodes and their aggregation (Table 4.1), distance
//! matrices with matched seeds, multidimensional scaling, the separation test, farthest
//! point sampling, random subsets, and the robustness of CartPole policies.

pub mod behaviour;
mod error;
pub mod fps;
pub mod matrix;
pub mod mds;
pub mod pairwise;
pub mod robustness;
pub mod separation;
pub mod subsets;

pub use error::AnalysisError;

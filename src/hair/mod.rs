//! A head of hair: the head and its scripted motion, scalp roots and their triangulation, guide
//! strands, the contact broad phase, interpolation of render hairs and a software renderer.

pub mod broad_phase;
pub mod guide;
pub mod head;
pub mod impacts;
pub mod interpolation;
pub mod penetration;
pub mod render;
pub mod scalp;
pub mod separate;

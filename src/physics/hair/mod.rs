//! A head of hair: the head and its scripted motion, scalp roots and their triangulation, guide
//! strands, the contact broad phase, the hair–head and hair–hair contact forces
//! ([`head_contact`], [`strand_contact`]), the post-step impulses, the scene they share
//! ([`scene::HeadScene`]), interpolation of render hairs and a software renderer.

pub mod broad_phase;
pub mod guide;
pub mod head;
pub mod head_contact;
pub mod impacts;
pub mod interpolation;
pub mod penetration;
pub mod render;
pub mod scalp;
pub mod scene;
pub mod separate;
pub mod strand_contact;

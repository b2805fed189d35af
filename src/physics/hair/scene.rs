//! The geometry of a head of hair that the model, the renderer and the checks share: the head,
//! the guides' dofs and roots, the contact and the post-step impulses. The hair model
//! ([`crate::physics::models::head`]) builds it; the hair modules read it.

use crate::physics::hair::guide::GuideDofs;
use crate::physics::hair::head::Head;
use crate::physics::hair::impacts::ImpactFilter;
use crate::physics::hair::separate::Separation;
use crate::physics::hair::strand_contact::StrandContact;

/// The scene's geometry, shared by the model, the renderer and the checks.
#[derive(Debug, Clone)]
pub struct HeadScene {
    pub head: Head,
    pub guides: Vec<GuideDofs>,
    /// Unit root direction of each guide (its scalp point is `head_radius` times it, at rest).
    pub roots: Vec<[f64; 3]>,
    pub wisp_radius: f64,
    pub length: f64,
    pub contact: StrandContact,
    /// How the draped guides were pulled apart before the start
    /// ([`separate`](crate::physics::hair::separate::separate)).
    pub separation: Separation,
    /// The post-step impulses between guides (`hair_impacts=true`), whose counts a run can read.
    pub impacts: Option<ImpactFilter>,
}

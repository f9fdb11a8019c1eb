//! The hybrid immersed boundary / finite element method (seed §2.3; IBAMR's IBFE): linear
//! simplices in 2D and 3D ([`mesh`]), stress laws ([`material`]), equal-weight quadrature
//! by refinement ([`quadrature`]) and the body that couples them to the fluid ([`body`]).

pub mod body;
pub mod dilatation;
pub mod material;
pub mod mesh;
pub mod quadratic;
pub mod quadrature;
pub mod tensor;

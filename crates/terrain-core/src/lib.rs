//! # terrain-core
//!
//! The vision pipeline that lets a wheel-legged rover see for itself that it is stuck
//! (after the thesis "Autonomous reconfigurability of a wheel-legged rover by active vision").
//!
//! ```
//! use terrain_core::frame::GrayImage;
//! use terrain_core::pipeline::{Pipeline, PipelineParams};
//!
//! // A 200x150 frame: dark backdrop above row 40, bright ground with one dark rock.
//! let mut frame = GrayImage::filled(200, 150, 150)?;
//! for y in 0..40 {
//!     frame.row_mut(y).fill(70);
//! }
//! for y in 100..110 {
//!     frame.row_mut(y)[60..75].fill(20);
//! }
//! let mut pipeline = Pipeline::new(PipelineParams::default())?;
//! let report = pipeline.process(frame.view(), 0.0)?;
//! assert_eq!(report.horizon.map(|h| h.row), Some(39));
//! assert_eq!(report.regions.len(), 1);
//! assert_eq!(report.regions[0].area, 150);
//! # Ok::<(), terrain_core::Error>(())
//! ```
//!
//! Per frame ([`pipeline::Pipeline::process`], reusing its buffers): the ground signature
//! (mean `A_g` and standard deviation `s_g` of a ground window, Eq. 2-3, [`ground`]), the horizon
//! line (Figure 7, [`horizon`]), the landmarks below it ([`landmarks`]) and their 8-connected
//! regions ([`regions`]). Over time, the [`motion::ImmobilityDetector`] compares a frame with the
//! one `tau` seconds earlier and says [`motion::VerdictKind::Moving`],
//! [`motion::VerdictKind::Stuck`] or [`motion::VerdictKind::Unknown`]. [`frame`] holds the image
//! types (a [`frame::GrayView`] borrows any buffer with a row stride), [`convert`] turns camera
//! formats into grey and resizes, [`camera`] maps pixels to metres on the ground.
//!
//! Each stage is a kernel `(&src, &mut dst or scratch, &params) -> Result<_, Error>` with an
//! allocating wrapper beside it, and one parameter struct whose `Default` is the thesis's value.
//!
//! The crate does no I/O, starts no threads, and allocates nothing per frame after warm-up.
//!
//! ## Where this differs from the thesis's Java (Appendix A)
//! The text is implemented, not the Java's defects:
//! - **Grey level**: the Java takes the low byte of the ARGB pixel, the blue channel; here
//!   [`convert`] computes BT.601 luma.
//! - **Ground mean**: the Java divides integers inside the mean (a truncated `A_g`) and by
//!   `width * 39` for a 40-row window; here the signature is exact ([`ground::ground_signature`]).
//! - **`mu1`**: the Java tests 60% of a row; the text's confidence interval (Section 3.2.1)
//!   gives 50%, the default here.
//! - **Region growing**: the Java bounds its column loop by the height where the width is
//!   meant, and compares a neighbour with the pixel it grows from rather than with the seed;
//!   [`regions::grow_regions`] compares with the seed, as the text says.
//! - **Third criterion**: the Java only checks that some region exists in the current frame and
//!   never compares with an earlier frame; [`motion`] matches landmarks against the frame `tau`
//!   seconds earlier.
//! - **No horizon**: the Java leaves the horizon at row 0 (and so never looks at row 0); here
//!   no horizon in view is `None` and the whole frame is ground.
#![deny(missing_docs)]

pub mod camera;
pub mod convert;
pub mod denoise;
pub mod error;
pub mod frame;
mod fused;
pub mod ground;
pub mod horizon;
pub mod landmarks;
pub mod motion;
pub mod pipeline;
pub mod regions;
pub mod simd;
pub mod synth;

pub use error::{Error, FrameError, Result};

/// The README's Rust examples, compiled and run as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../../../README.md")]
pub struct ReadmeDoctests;

//! `Pipeline::take_label_image` and `Pipeline::give_label_buffer`: label images handed over
//! without a copy are the ones the pipeline would have kept, whatever buffer they were painted
//! into (given back dirty, of another size, or new).

use terrain_core::frame::{GrayImage, LabelImage};
use terrain_core::pipeline::{Pipeline, PipelineParams};
use terrain_core::simd::Dispatch;
use terrain_core::synth::{Scene, SceneParams};

fn frames(sizes: &[(usize, usize)]) -> Vec<GrayImage> {
    sizes
        .iter()
        .enumerate()
        .map(|(i, &(w, h))| {
            let scene = Scene::new(SceneParams::new(w, h)).unwrap();
            scene.render_image(0.03 * i as f64, i as u64).unwrap()
        })
        .collect()
}

fn labelled() -> PipelineParams {
    PipelineParams {
        label_image: true,
        ..PipelineParams::default()
    }
}

#[test]
fn taken_label_images_equal_the_kept_ones_at_every_level() {
    let sizes = [
        (200, 150),
        (200, 150),
        (97, 61),
        (320, 240),
        (33, 13),
        (200, 150),
        (640, 480),
        (24, 18),
        (200, 150),
    ];
    let frames = frames(&sizes);
    for dispatch in [Dispatch::Scalar, Dispatch::Auto] {
        let mut keeper = Pipeline::new(labelled()).unwrap();
        let mut taker = Pipeline::new(labelled()).unwrap();
        keeper.set_dispatch(dispatch).unwrap();
        taker.set_dispatch(dispatch).unwrap();
        let mut spare: Option<LabelImage> = None;
        for (i, f) in frames.iter().enumerate() {
            if let Some(mut buf) = spare.take() {
                buf.as_raw_mut().fill(0xdead_beef); // dirty: every label is repainted
                assert!(taker.give_label_buffer(buf).is_none());
            }
            let t = i as f64 * 0.1;
            let want = keeper.process(f.view(), t).unwrap().clone();
            assert_eq!(taker.process(f.view(), t).unwrap(), &want);
            let kept = keeper.label_image().unwrap();
            let taken = taker.take_label_image().unwrap();
            assert_eq!(&taken, kept, "frame {i} at {dispatch:?}");
            assert!(taker.label_image().is_none());
            assert!(taker.take_label_image().is_none(), "taken once");
            // every other frame the buffer is given back, else the pipeline allocates one
            if i % 2 == 0 {
                spare = Some(taken);
            }
        }
    }
}

#[test]
fn a_buffer_the_pipeline_does_not_need_is_given_back() {
    let f = &frames(&[(80, 60)])[0];
    let spare = || LabelImage::new(5, 5).unwrap();
    let mut plain = Pipeline::new(PipelineParams::default()).unwrap();
    assert!(
        plain.give_label_buffer(spare()).is_some(),
        "no label image kept"
    );
    plain.process(f.view(), 0.0).unwrap();
    assert!(plain.take_label_image().is_none());
    let mut p = Pipeline::new(labelled()).unwrap();
    assert!(p.take_label_image().is_none(), "before any frame");
    assert!(
        p.give_label_buffer(spare()).is_none(),
        "kept for the first frame"
    );
    assert!(
        p.give_label_buffer(spare()).is_some(),
        "one spare is enough"
    );
    p.process(f.view(), 0.0).unwrap();
    assert!(p.give_label_buffer(spare()).is_some(), "it has its buffer");
    assert!(p.take_label_image().is_some());
    assert!(p.process(f.view(), -1.0).is_err()); // dropped frame: nothing to take
    assert!(p.take_label_image().is_none());
}

//! The yardsticks of `../shared/data/README.md`, measured by our own code:
//! k = 1 nearest neighbour on a window's `|m|` (PAA to 32 points), and on its
//! world-frame levels (`|m_h|`, `m_z`, `|m|`, 32 points each, standardised
//! with the training set).

use crate::dataset::{fit_level_norm, standardised, Dataset};

/// Which vector the neighbours are found by.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KnnInput {
    /// `|m|` only (the third level projection).
    Magnitude,
    /// All three standardised levels.
    Levels,
}

/// Predicts each test window's position as that of its nearest training window.
pub fn predict(train: &Dataset, test: &Dataset, size: usize, input: KnnInput) -> Vec<[f32; 2]> {
    let norm = fit_level_norm(train, size);
    let vec_of = |levels: &[f32]| -> Vec<f32> {
        match input {
            KnnInput::Magnitude => levels[2 * size..3 * size].to_vec(),
            KnnInput::Levels => standardised(&norm, levels, size),
        }
    };
    let train_vecs: Vec<Vec<f32>> = train.windows.iter().map(|w| vec_of(&w.levels)).collect();
    test.windows
        .iter()
        .map(|w| {
            let q = vec_of(&w.levels);
            let mut best = (f32::INFINITY, 0);
            for (i, v) in train_vecs.iter().enumerate() {
                let d: f32 = v.iter().zip(&q).map(|(a, b)| (a - b) * (a - b)).sum();
                if d < best.0 {
                    best = (d, i);
                }
            }
            train.windows[best.1].target
        })
        .collect()
}

/// Predicts every test window at the training targets' mean.
pub fn predict_mean(train: &Dataset, test: &Dataset) -> Vec<[f32; 2]> {
    let n = train.windows.len().max(1) as f32;
    let m = train.windows.iter().fold([0.0f32; 2], |a, w| {
        [a[0] + w.target[0] / n, a[1] + w.target[1] / n]
    });
    vec![m; test.windows.len()]
}

//! Pre-flight prediction for the Matrice 100 delivery flights: the route simplification
//! on synthetic data. The tests on the recorded flights are in `tests/recorded/m100.rs`
//! (root package).

use sortie_validate::m100_replay::preflight::rdp;

#[test]
fn rdp_keeps_the_corners_of_a_noisy_triangle() {
    // A triangle (0,0) → (100,0) → (50,80) → (0,0), 1 m points, ±1 m zig-zag noise.
    let corners: [[f64; 2]; 4] = [[0.0, 0.0], [100.0, 0.0], [50.0, 80.0], [0.0, 0.0]];
    let mut p = Vec::new();
    for w in corners.windows(2) {
        let (a, b) = (w[0], w[1]);
        let len: f64 = (b[0] - a[0]).hypot(b[1] - a[1]);
        let n = len.round() as usize;
        for i in 0..n {
            let f = i as f64 / n as f64;
            let noise = if i % 2 == 0 { 1.0 } else { -1.0 };
            p.push([
                a[0] + f * (b[0] - a[0]) + noise,
                a[1] + f * (b[1] - a[1]) - noise,
            ]);
        }
    }
    p.push([0.0, 0.0]);
    let keep = rdp(&p, 5.0);
    assert_eq!(keep.len(), 4, "{keep:?}");
    for (k, c) in keep.iter().zip(&corners) {
        let q = p[*k];
        assert!((q[0] - c[0]).hypot(q[1] - c[1]) < 3.0, "{q:?} vs {c:?}");
    }
}

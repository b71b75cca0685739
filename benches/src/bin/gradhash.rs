//! A hash of the bits of the gradient on several problems (docs/model.md §7; tubes of 5, 6, 7, 9 and
//! 1024 nodes; a general-beta1 tube), to check that a change of the hot loops leaves the
//! results bitwise unchanged: run before and after, compare the lines. The bits are those of
//! the CPU feature level that runs (named on stderr; docs/performance.md, "CPU feature
//! levels"): `TG1D_CPU=baseline` gives the baseline level's.
//! `cargo run --release -p tg1d-benches --bin gradhash`
use tg1d_benches::{spec7, truth, tube, tube_obs};
use tg1d_core::adjoint::{gradient, InputVector};

/// FNV-1a over the bits of every entry.
fn hash(g: &InputVector) -> u64 {
    let scalars = [g.alpha, g.kr, g.beta1];
    let all =
        g.a0.iter()
            .chain(&g.beta0)
            .chain(&g.inlet)
            .chain(&g.outlet)
            .chain(&g.initial_area)
            .chain(&g.initial_flux)
            .chain(&g.windkessel)
            .chain(scalars.iter());
    let mut x: u64 = 0xcbf2_9ce4_8422_2325;
    for v in all {
        x ^= v.to_bits();
        x = x.wrapping_mul(0x100_0000_01b3);
    }
    x
}

fn main() {
    eprintln!("CPU feature level: {}", tg1d_core::cpu::level());
    let t = truth();
    let (p, o) = spec7(&t);
    println!("spec7 {:016x}", hash(&gradient(&p, &o, None).unwrap().1));
    for n in [5usize, 6, 7, 9, 1024] {
        let p = tube(n, 300);
        let o = tube_obs(&p);
        println!("tube{n} {:016x}", hash(&gradient(&p, &o, None).unwrap().1));
    }
    // the general power path (beta1 != 1/2)
    let p = tube(37, 300);
    let v = p.vessel();
    let v = tg1d_core::model::Vessel::builder(v.mesh().clone(), v.a0().to_vec())
        .beta0(v.beta0().to_vec())
        .beta1(0.55)
        .alpha(v.alpha())
        .friction(v.kr())
        .density(v.rho())
        .external_pressure(v.pext())
        .build()
        .unwrap();
    let p = p.clone().with_vessel(v).unwrap();
    let o = tube_obs(&p);
    println!(
        "tube37_beta1 {:016x}",
        hash(&gradient(&p, &o, None).unwrap().1)
    );
}

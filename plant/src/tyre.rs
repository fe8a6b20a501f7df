//! PAC2002 (MF-Tyre 5.2) steady-state tyre: pure-slip Fx, Fy, Mz with scaling factors, load
//! dependence, a friction-ellipse combined-slip reduction and left/right mirroring.
//!
//! Formulas as in Adams/Tire PAC2002 and Pacejka (2006) section 4.3.2 (see docs/physics.md 1.1),
//! ISO sign convention: alpha > 0 gives Fy < 0 with the book data (PKY1 < 0), which is exactly
//! the paper's eq 22/23 convention. The slip angle is used directly (no tan), as
//! docs/physics.md 1.1 allows (0.4 % at 6 deg).
//!
//! Speed matters (four tyres, four derivative evaluations per 1 ms step), so the evaluation is
//! split: [`Tyre::at_load`] computes everything that depends on load and camber once per step
//! (the vertical loads are held over a step, see `vehicle`), and [`LoadedTyre::fx_fy`] evaluates
//! the slip-dependent part with four `atan`, two `sin` and one `sqrt`. The vehicle uses the
//! four-lane forms of the same code ([`TyreSet4`], [`LoadedTyres4`]: one lane per tyre, the
//! load-independent subexpressions evaluated once at construction), which give the same bits.
//!
//! Combined slip: the book data set has no combined-slip coefficients (docs/physics.md 1.2), so the
//! pure-slip curves are combined by normalised slip (a similarity method): with the shifted slips
//! `k = kappa + SHx`, `a = alpha + SHy` and `nx = k |Kx/Dx|`, `ny = a |Ky/Dy|` (slip in units of
//! "linear force would reach the peak"), `rho = sqrt(nx^2 + ny^2)`, each curve is evaluated at the
//! equivalent slip of the combined magnitude and weighted by its share of the slip vector:
//! `Fx = Fx0'(sgn(k) rho |Dx/Kx|) |nx|/rho + SVx`, `Fy = Fy0'(sgn(a) rho |Dy/Ky|) |ny|/rho + SVy`
//! (primes: without the vertical shift). Properties: pure slip is reproduced exactly; in the
//! linear range the two forces are independent (Kx kappa, Ky alpha); the force vector never
//! leaves the ellipse with semi-axes |Dx|, |Dy| (around the SV offsets); once sliding, it points
//! along the normalised slip vector, so a spinning or locked wheel loses its side force.
//! The aligning moment uses the combined Fy: `Mz = -t(alpha) Fy + Mzr(alpha)`.
//!
//! Mirroring: the data set is taken as measured on a left-hand tyre (Adams `TYRESIDE = 'LEFT'`).
//! A right-hand tyre is the mirror image: `Fy_R(k, a) = -Fy(k, -a)`, `Mz_R(k, a) = -Mz(k, -a)`,
//! `Fx_R(k, a) = Fx(k, -a)`, which cancels the conicity/ply-steer offsets (PHY1, PVY1, QHZ1)
//! between the sides of the car.

use crate::fastmath;
use crate::lanes::{Base, Isa, Lanes, Mask, F4, M4};
use crate::params::TyreParams;
use core::f64::consts::FRAC_2_PI;

/// Which side of the car a tyre is mounted on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Side {
    /// As measured (the data set's own side).
    Left,
    /// Mirrored.
    Right,
}

/// Which axle (selects the per-axle LKY).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axle {
    /// Front axle.
    Front,
    /// Rear axle.
    Rear,
}

/// PAC2002 scaling factors (all 1 = the data set as measured).
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(missing_docs)]
pub struct Scaling {
    pub lfzo: f64,
    pub lcx: f64,
    pub lmux: f64,
    pub lex: f64,
    pub lkx: f64,
    pub lhx: f64,
    pub lvx: f64,
    pub lgax: f64,
    pub lcy: f64,
    pub lmuy: f64,
    pub ley: f64,
    pub lky: f64,
    pub lhy: f64,
    pub lvy: f64,
    pub lgay: f64,
    pub ltr: f64,
    pub lres: f64,
    pub lgaz: f64,
}

impl Default for Scaling {
    fn default() -> Self {
        Self {
            lfzo: 1.0,
            lcx: 1.0,
            lmux: 1.0,
            lex: 1.0,
            lkx: 1.0,
            lhx: 1.0,
            lvx: 1.0,
            lgax: 1.0,
            lcy: 1.0,
            lmuy: 1.0,
            ley: 1.0,
            lky: 1.0,
            lhy: 1.0,
            lvy: 1.0,
            lgay: 1.0,
            ltr: 1.0,
            lres: 1.0,
            lgaz: 1.0,
        }
    }
}

impl Scaling {
    /// The vehicle's scaling: per-axle LKY (docs/physics.md 1.3) and road friction as
    /// LMUX = LMUY = mu relative to the test surface (docs/physics.md 1.1, standard MF practice).
    pub fn for_axle(p: &TyreParams, axle: Axle, mu: f64) -> Self {
        Self {
            lky: match axle {
                Axle::Front => p.lky_front,
                Axle::Rear => p.lky_rear,
            },
            lmux: mu,
            lmuy: mu,
            ..Self::default()
        }
    }
}

/// Forces and moment of one tyre in the wheel frame (ISO: x forward, y left, z up).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct TyreForces {
    /// Longitudinal force \[N\].
    pub fx_n: f64,
    /// Lateral force \[N\].
    pub fy_n: f64,
    /// Aligning moment [N m].
    pub mz_nm: f64,
}

/// One tyre: coefficients, scaling and side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tyre {
    /// Coefficients (the per-axle LKY inside are not used; the scaling carries LKY).
    pub coeffs: TyreParams,
    /// Scaling factors.
    pub scaling: Scaling,
    /// Mounting side.
    pub side: Side,
}

/// A tyre with its load-dependent coefficients evaluated (valid while Fz and camber are held).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoadedTyre {
    mirrored: bool,
    zero: bool,
    // Fx
    shx: f64,
    cx: f64,
    dx: f64,
    bx: f64,
    ex_pos: f64,
    ex_neg: f64,
    svx: f64,
    // Fy
    shy: f64,
    svy: f64,
    cy: f64,
    dy: f64,
    by: f64,
    ey_pos: f64,
    ey_neg: f64,
    /// |Kx/Dx|: slip ratio to normalised slip.
    nx_per_slip: f64,
    /// |Ky/Dy|: slip angle to normalised slip [1/rad].
    ny_per_slip: f64,
    /// Cornering stiffness dFy/dalpha at alpha = -SHy [N/rad] (negative in ISO).
    pub ky_n_rad: f64,
    /// Longitudinal slip stiffness \[N\] (per unit slip ratio).
    pub kx_n: f64,
    // Mz
    sht: f64,
    bt: f64,
    ct: f64,
    dt: f64,
    et0: f64,
    et_k: f64,
    shf: f64,
    br: f64,
    dr: f64,
}

impl Tyre {
    /// A tyre from its data set, scaling and side.
    pub fn new(coeffs: &TyreParams, scaling: Scaling, side: Side) -> Self {
        Self {
            coeffs: *coeffs,
            scaling,
            side,
        }
    }

    /// The tyre the vehicle mounts at `axle`/`side` of parameter set `p` on road friction `mu`
    /// (per-axle LKY, LMUX = LMUY = mu): what `sbw tyre-curve` should plot.
    pub fn of_vehicle(p: &crate::params::Params, axle: Axle, side: Side, mu: f64) -> Self {
        Self::new(&p.tyre, Scaling::for_axle(&p.tyre, axle, mu), side)
    }

    /// Evaluates the load- and camber-dependent coefficients at `fz_n` (clamped at 0: a lifted
    /// wheel produces no force) and camber `gamma_rad`.
    pub fn at_load(&self, fz_n: f64, gamma_rad: f64) -> LoadedTyre {
        let c = &self.coeffs;
        let s = &self.scaling;
        let mirrored = self.side == Side::Right;
        if fz_n.is_nan() || fz_n <= 0.0 {
            return LoadedTyre {
                mirrored,
                zero: true,
                ..Default::default()
            };
        }
        let fz = fz_n;
        let gamma = if mirrored { -gamma_rad } else { gamma_rad };
        let fz0p = c.fnomin_n * s.lfzo;
        let dfz = (fz - fz0p) / fz0p;

        // Longitudinal.
        let gx = gamma * s.lgax;
        let shx = (c.phx1 + c.phx2 * dfz) * s.lhx;
        let cx = c.pcx1 * s.lcx;
        let mux = (c.pdx1 + c.pdx2 * dfz) * (1.0 - c.pdx3 * gx * gx) * s.lmux;
        let dx = mux * fz;
        let ex_base = (c.pex1 + c.pex2 * dfz + c.pex3 * dfz * dfz) * s.lex;
        let ex_pos = (ex_base * (1.0 - c.pex4)).min(1.0);
        let ex_neg = (ex_base * (1.0 + c.pex4)).min(1.0);
        let kx = fz * (c.pkx1 + c.pkx2 * dfz) * (c.pkx3 * dfz).exp() * s.lkx;
        let bx = kx / (cx * dx);
        let svx = fz * (c.pvx1 + c.pvx2 * dfz) * s.lvx * s.lmux;

        // Lateral.
        let gy = gamma * s.lgay;
        let shy = (c.phy1 + c.phy2 * dfz) * s.lhy + c.phy3 * gy;
        let svy = fz * ((c.pvy1 + c.pvy2 * dfz) * s.lvy + (c.pvy3 + c.pvy4 * dfz) * gy) * s.lmuy;
        let cy = c.pcy1 * s.lcy;
        let muy = (c.pdy1 + c.pdy2 * dfz) * (1.0 - c.pdy3 * gy * gy) * s.lmuy;
        let dy = muy * fz;
        let ey_base = (c.pey1 + c.pey2 * dfz) * s.ley;
        let ey_cam = c.pey3 + c.pey4 * gy;
        let ey_pos = (ey_base * (1.0 - ey_cam)).min(1.0);
        let ey_neg = (ey_base * (1.0 + ey_cam)).min(1.0);
        let ky = c.pky1
            * c.fnomin_n
            * fastmath::sin(2.0 * fastmath::atan(fz / (c.pky2 * c.fnomin_n * s.lfzo)))
            * (1.0 - c.pky3 * gy.abs())
            * s.lfzo
            * s.lky;
        let by = ky / (cy * dy);

        // Aligning moment.
        let gz = gamma * s.lgaz;
        let sht = c.qhz1 + c.qhz2 * dfz + (c.qhz3 + c.qhz4 * dfz) * gz;
        let bt = (c.qbz1 + c.qbz2 * dfz + c.qbz3 * dfz * dfz)
            * (1.0 + c.qbz4 * gz + c.qbz5 * gz.abs())
            * s.lky
            / s.lmuy;
        let ct = c.qcz1;
        let dt = fz
            * (c.qdz1 + c.qdz2 * dfz)
            * (1.0 + c.qdz3 * gz + c.qdz4 * gz * gz)
            * (c.unloaded_radius_m / fz0p)
            * s.ltr;
        let et0 = c.qez1 + c.qez2 * dfz + c.qez3 * dfz * dfz;
        let et_k = c.qez4 + c.qez5 * gz;
        let shf = shy + svy / ky;
        let br = c.qbz9 * s.lky / s.lmuy + c.qbz10 * by * cy;
        let dr = fz
            * ((c.qdz6 + c.qdz7 * dfz) * s.lres + (c.qdz8 + c.qdz9 * dfz) * gz)
            * c.unloaded_radius_m
            * s.lmuy;

        LoadedTyre {
            mirrored,
            zero: false,
            shx,
            cx,
            dx,
            bx,
            ex_pos,
            ex_neg,
            svx,
            shy,
            svy,
            cy,
            dy,
            by,
            ey_pos,
            ey_neg,
            nx_per_slip: (kx / dx).abs(),
            ny_per_slip: (ky / dy).abs(),
            ky_n_rad: ky,
            kx_n: kx,
            sht,
            bt,
            ct,
            dt,
            et0,
            et_k,
            shf,
            br,
            dr,
        }
    }

    /// Convenience: forces at load `fz_n`, slip ratio `kappa`, slip angle `alpha_rad`, no camber.
    pub fn forces(&self, fz_n: f64, kappa: f64, alpha_rad: f64) -> TyreForces {
        let t = self.at_load(fz_n, 0.0);
        let (fx_n, fy_n) = t.fx_fy(kappa, alpha_rad);
        TyreForces {
            fx_n,
            fy_n,
            mz_nm: t.mz(alpha_rad, fy_n),
        }
    }
}

/// The magic formula `D sin(C atan(B x - E (B x - atan(B x))))`.
#[inline(always)]
fn magic(b: f64, c: f64, d: f64, e: f64, x: f64) -> f64 {
    let bx = b * x;
    d * fastmath::sin(c * fastmath::atan(bx - e * (bx - fastmath::atan(bx))))
}

impl LoadedTyre {
    /// Pure-slip `(Fx0(kappa), Fy0(alpha))` \[N\] (each force as if the other slip were zero).
    #[inline]
    pub fn pure(&self, kappa: f64, alpha_rad: f64) -> (f64, f64) {
        if self.zero {
            return (0.0, 0.0);
        }
        let alpha = if self.mirrored { -alpha_rad } else { alpha_rad };
        let kx = kappa + self.shx;
        let ex = if kx >= 0.0 { self.ex_pos } else { self.ex_neg };
        let fx0 = magic(self.bx, self.cx, self.dx, ex, kx) + self.svx;
        let ay = alpha + self.shy;
        let ey = if ay >= 0.0 { self.ey_pos } else { self.ey_neg };
        let fy0 = magic(self.by, self.cy, self.dy, ey, ay) + self.svy;
        (fx0, if self.mirrored { -fy0 } else { fy0 })
    }

    /// Combined-slip Fx and Fy \[N\] at slip ratio `kappa` and slip angle `alpha_rad` (normalised
    /// slip method, see the module doc).
    #[inline(always)]
    pub fn fx_fy(&self, kappa: f64, alpha_rad: f64) -> (f64, f64) {
        if self.zero {
            return (0.0, 0.0);
        }
        let alpha = if self.mirrored { -alpha_rad } else { alpha_rad };
        let ks = kappa + self.shx;
        let a_s = alpha + self.shy;
        let nx = ks * self.nx_per_slip;
        let ny = a_s * self.ny_per_slip;
        let rho = (nx * nx + ny * ny).sqrt();
        let (mut fx, mut fy) = (self.svx, self.svy);
        if rho > 1e-12 {
            let k_eq = ks.signum() * rho / self.nx_per_slip;
            let a_eq = a_s.signum() * rho / self.ny_per_slip;
            let ex = if k_eq >= 0.0 {
                self.ex_pos
            } else {
                self.ex_neg
            };
            let ey = if a_eq >= 0.0 {
                self.ey_pos
            } else {
                self.ey_neg
            };
            fx += magic(self.bx, self.cx, self.dx, ex, k_eq) * (nx.abs() / rho);
            fy += magic(self.by, self.cy, self.dy, ey, a_eq) * (ny.abs() / rho);
        }
        (fx, if self.mirrored { -fy } else { fy })
    }

    /// Aligning moment [N m] at slip angle `alpha_rad` carrying lateral force `fy_n` (the value
    /// returned by [`Self::fx_fy`] for the same slip).
    #[inline]
    pub fn mz(&self, alpha_rad: f64, fy_n: f64) -> f64 {
        if self.zero {
            return 0.0;
        }
        let (alpha, fy) = if self.mirrored {
            (-alpha_rad, -fy_n)
        } else {
            (alpha_rad, fy_n)
        };
        let trail = self.pneumatic_trail_m(alpha);
        let ar = alpha + self.shf;
        let u = self.br * ar;
        let mzr = self.dr / (1.0 + u * u).sqrt() * fastmath::cos(alpha); // cos(atan(u)) = 1/sqrt(1 + u^2)
        let mz = -trail * fy + mzr;
        if self.mirrored {
            -mz
        } else {
            mz
        }
    }

    /// Pneumatic trail \[m\] at slip angle `alpha_rad` of the data set's own side (the value is
    /// the same for a mirrored tyre at the mirrored angle).
    pub fn pneumatic_trail_m(&self, alpha_rad: f64) -> f64 {
        if self.zero {
            return 0.0;
        }
        let at = alpha_rad + self.sht;
        let bat = self.bt * at;
        let et = (self.et0
            * (1.0 + self.et_k * FRAC_2_PI * fastmath::atan(self.bt * self.ct * at)))
        .min(1.0);
        self.dt
            * fastmath::cos(self.ct * fastmath::atan(bat - et * (bat - fastmath::atan(bat))))
            * fastmath::cos(alpha_rad)
    }
}

/// The four tyres of the car with their loads applied, as structure of arrays (lane i = tyre i):
/// the fields of [`LoadedTyre`], for [`LoadedTyres4::fx_fy`] and [`LoadedTyres4::mz`], the hot
/// path of the vehicle derivative.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LoadedTyres4 {
    mirrored: M4,
    zero: M4,
    shx: F4,
    cx: F4,
    dx: F4,
    bx: F4,
    ex_pos: F4,
    ex_neg: F4,
    svx: F4,
    shy: F4,
    svy: F4,
    cy: F4,
    dy: F4,
    by: F4,
    ey_pos: F4,
    ey_neg: F4,
    nx_per_slip: F4,
    ny_per_slip: F4,
    ky_n_rad: F4,
    kx_n: F4,
    sht: F4,
    bt: F4,
    ct: F4,
    dt: F4,
    et0: F4,
    et_k: F4,
    shf: F4,
    br: F4,
    dr: F4,
}

/// The load-independent parts of [`Tyre::at_load`] for four tyres at a fixed camber, evaluated
/// once (same expressions, so the same values), so that [`TyreSet4::at_load`] does only the
/// load-dependent arithmetic, on four lanes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TyreSet4 {
    mirrored: M4,
    fz0p: F4,
    phx1: F4,
    phx2: F4,
    lhx: F4,
    cx: F4,
    pdx1: F4,
    pdx2: F4,
    gx_factor: F4,
    lmux: F4,
    pex1: F4,
    pex2: F4,
    pex3: F4,
    lex: F4,
    one_minus_pex4: F4,
    one_plus_pex4: F4,
    pkx1: F4,
    pkx2: F4,
    pkx3: F4,
    lkx: F4,
    pvx1: F4,
    pvx2: F4,
    lvx: F4,
    phy1: F4,
    phy2: F4,
    lhy: F4,
    phy3_gy: F4,
    pvy1: F4,
    pvy2: F4,
    lvy: F4,
    pvy3: F4,
    pvy4: F4,
    gy: F4,
    lmuy: F4,
    cy: F4,
    pdy1: F4,
    pdy2: F4,
    gy_factor: F4,
    pey1: F4,
    pey2: F4,
    ley: F4,
    one_minus_ey_cam: F4,
    one_plus_ey_cam: F4,
    pky1_fnomin: F4,
    pky2_fnomin_lfzo: F4,
    ky_gamma_factor: F4,
    lfzo: F4,
    lky: F4,
    qhz1: F4,
    qhz2: F4,
    qhz3: F4,
    qhz4: F4,
    gz: F4,
    qbz1: F4,
    qbz2: F4,
    qbz3: F4,
    bt_gamma_factor: F4,
    ct: F4,
    qdz1: F4,
    qdz2: F4,
    dt_gamma_factor: F4,
    radius_per_fz0p: F4,
    ltr: F4,
    qez1: F4,
    qez2: F4,
    qez3: F4,
    et_k: F4,
    br0: F4,
    qbz10: F4,
    qdz6: F4,
    qdz7: F4,
    lres: F4,
    qdz8: F4,
    qdz9: F4,
    radius: F4,
}

impl TyreSet4 {
    /// The four tyres (lane i = `tyres[i]`) at camber `gamma_rad`.
    pub fn new(tyres: &[Tyre; 4], gamma_rad: f64) -> Self {
        // Each closure is the scalar subexpression of `at_load`, written the same way.
        let f = |g: &dyn Fn(&TyreParams, &Scaling, f64) -> f64| {
            let lane = |t: &Tyre| {
                let gamma = if t.side == Side::Right {
                    -gamma_rad
                } else {
                    gamma_rad
                };
                g(&t.coeffs, &t.scaling, gamma)
            };
            F4::new([
                lane(&tyres[0]),
                lane(&tyres[1]),
                lane(&tyres[2]),
                lane(&tyres[3]),
            ])
        };
        Self {
            mirrored: M4::from_bools(tyres.map(|t| t.side == Side::Right)),
            fz0p: f(&|c, s, _| c.fnomin_n * s.lfzo),
            phx1: f(&|c, _, _| c.phx1),
            phx2: f(&|c, _, _| c.phx2),
            lhx: f(&|_, s, _| s.lhx),
            cx: f(&|c, s, _| c.pcx1 * s.lcx),
            pdx1: f(&|c, _, _| c.pdx1),
            pdx2: f(&|c, _, _| c.pdx2),
            gx_factor: f(&|c, s, g| {
                let gx = g * s.lgax;
                1.0 - c.pdx3 * gx * gx
            }),
            lmux: f(&|_, s, _| s.lmux),
            pex1: f(&|c, _, _| c.pex1),
            pex2: f(&|c, _, _| c.pex2),
            pex3: f(&|c, _, _| c.pex3),
            lex: f(&|_, s, _| s.lex),
            one_minus_pex4: f(&|c, _, _| 1.0 - c.pex4),
            one_plus_pex4: f(&|c, _, _| 1.0 + c.pex4),
            pkx1: f(&|c, _, _| c.pkx1),
            pkx2: f(&|c, _, _| c.pkx2),
            pkx3: f(&|c, _, _| c.pkx3),
            lkx: f(&|_, s, _| s.lkx),
            pvx1: f(&|c, _, _| c.pvx1),
            pvx2: f(&|c, _, _| c.pvx2),
            lvx: f(&|_, s, _| s.lvx),
            phy1: f(&|c, _, _| c.phy1),
            phy2: f(&|c, _, _| c.phy2),
            lhy: f(&|_, s, _| s.lhy),
            phy3_gy: f(&|c, s, g| c.phy3 * (g * s.lgay)),
            pvy1: f(&|c, _, _| c.pvy1),
            pvy2: f(&|c, _, _| c.pvy2),
            lvy: f(&|_, s, _| s.lvy),
            pvy3: f(&|c, _, _| c.pvy3),
            pvy4: f(&|c, _, _| c.pvy4),
            gy: f(&|_, s, g| g * s.lgay),
            lmuy: f(&|_, s, _| s.lmuy),
            cy: f(&|c, s, _| c.pcy1 * s.lcy),
            pdy1: f(&|c, _, _| c.pdy1),
            pdy2: f(&|c, _, _| c.pdy2),
            gy_factor: f(&|c, s, g| {
                let gy = g * s.lgay;
                1.0 - c.pdy3 * gy * gy
            }),
            pey1: f(&|c, _, _| c.pey1),
            pey2: f(&|c, _, _| c.pey2),
            ley: f(&|_, s, _| s.ley),
            one_minus_ey_cam: f(&|c, s, g| 1.0 - (c.pey3 + c.pey4 * (g * s.lgay))),
            one_plus_ey_cam: f(&|c, s, g| 1.0 + (c.pey3 + c.pey4 * (g * s.lgay))),
            pky1_fnomin: f(&|c, _, _| c.pky1 * c.fnomin_n),
            pky2_fnomin_lfzo: f(&|c, s, _| c.pky2 * c.fnomin_n * s.lfzo),
            ky_gamma_factor: f(&|c, s, g| 1.0 - c.pky3 * (g * s.lgay).abs()),
            lfzo: f(&|_, s, _| s.lfzo),
            lky: f(&|_, s, _| s.lky),
            qhz1: f(&|c, _, _| c.qhz1),
            qhz2: f(&|c, _, _| c.qhz2),
            qhz3: f(&|c, _, _| c.qhz3),
            qhz4: f(&|c, _, _| c.qhz4),
            gz: f(&|_, s, g| g * s.lgaz),
            qbz1: f(&|c, _, _| c.qbz1),
            qbz2: f(&|c, _, _| c.qbz2),
            qbz3: f(&|c, _, _| c.qbz3),
            bt_gamma_factor: f(&|c, s, g| {
                let gz = g * s.lgaz;
                1.0 + c.qbz4 * gz + c.qbz5 * gz.abs()
            }),
            ct: f(&|c, _, _| c.qcz1),
            qdz1: f(&|c, _, _| c.qdz1),
            qdz2: f(&|c, _, _| c.qdz2),
            dt_gamma_factor: f(&|c, s, g| {
                let gz = g * s.lgaz;
                1.0 + c.qdz3 * gz + c.qdz4 * gz * gz
            }),
            radius_per_fz0p: f(&|c, s, _| c.unloaded_radius_m / (c.fnomin_n * s.lfzo)),
            ltr: f(&|_, s, _| s.ltr),
            qez1: f(&|c, _, _| c.qez1),
            qez2: f(&|c, _, _| c.qez2),
            qez3: f(&|c, _, _| c.qez3),
            et_k: f(&|c, s, g| c.qez4 + c.qez5 * (g * s.lgaz)),
            br0: f(&|c, s, _| c.qbz9 * s.lky / s.lmuy),
            qbz10: f(&|c, _, _| c.qbz10),
            qdz6: f(&|c, _, _| c.qdz6),
            qdz7: f(&|c, _, _| c.qdz7),
            lres: f(&|_, s, _| s.lres),
            qdz8: f(&|c, _, _| c.qdz8),
            qdz9: f(&|c, _, _| c.qdz9),
            radius: f(&|c, _, _| c.unloaded_radius_m),
        }
    }

    /// [`Tyre::at_load`] of the four tyres at loads `fz_n`, bit for bit the same per lane.
    #[inline(always)]
    pub fn at_load(&self, fz_n: F4) -> LoadedTyres4 {
        self.at_load_lanes(Base, fz_n)
    }

    /// [`TyreSet4::at_load`] for any lane instruction set.
    #[inline(always)]
    pub fn at_load_lanes<I: Isa>(&self, isa: I, fz_n: I::F) -> LoadedTyres4 {
        let t = self;
        let l = |v: F4| isa.load(v);
        let k = |v: f64| isa.splat(v);
        let fz = fz_n;
        let dfz = (fz - l(t.fz0p)) / l(t.fz0p);
        let shx = (l(t.phx1) + l(t.phx2) * dfz) * l(t.lhx);
        let mux = (l(t.pdx1) + l(t.pdx2) * dfz) * l(t.gx_factor) * l(t.lmux);
        let dx = mux * fz;
        let ex_base = (l(t.pex1) + l(t.pex2) * dfz + l(t.pex3) * dfz * dfz) * l(t.lex);
        let ex_pos = (ex_base * l(t.one_minus_pex4)).min(k(1.0));
        let ex_neg = (ex_base * l(t.one_plus_pex4)).min(k(1.0));
        let kx = fz * (l(t.pkx1) + l(t.pkx2) * dfz) * (l(t.pkx3) * dfz).exp() * l(t.lkx);
        let bx = kx / (l(t.cx) * dx);
        let svx = fz * (l(t.pvx1) + l(t.pvx2) * dfz) * l(t.lvx) * l(t.lmux);
        let shy = (l(t.phy1) + l(t.phy2) * dfz) * l(t.lhy) + l(t.phy3_gy);
        let svy = fz
            * ((l(t.pvy1) + l(t.pvy2) * dfz) * l(t.lvy) + (l(t.pvy3) + l(t.pvy4) * dfz) * l(t.gy))
            * l(t.lmuy);
        let muy = (l(t.pdy1) + l(t.pdy2) * dfz) * l(t.gy_factor) * l(t.lmuy);
        let dy = muy * fz;
        let ey_base = (l(t.pey1) + l(t.pey2) * dfz) * l(t.ley);
        let ey_pos = (ey_base * l(t.one_minus_ey_cam)).min(k(1.0));
        let ey_neg = (ey_base * l(t.one_plus_ey_cam)).min(k(1.0));
        let ky = l(t.pky1_fnomin)
            * fastmath::sin_lanes(
                isa,
                k(2.0) * fastmath::atan_lanes(isa, fz / l(t.pky2_fnomin_lfzo)),
            )
            * l(t.ky_gamma_factor)
            * l(t.lfzo)
            * l(t.lky);
        let by = ky / (l(t.cy) * dy);
        let sht = l(t.qhz1) + l(t.qhz2) * dfz + (l(t.qhz3) + l(t.qhz4) * dfz) * l(t.gz);
        let bt =
            (l(t.qbz1) + l(t.qbz2) * dfz + l(t.qbz3) * dfz * dfz) * l(t.bt_gamma_factor) * l(t.lky)
                / l(t.lmuy);
        let dt = fz
            * (l(t.qdz1) + l(t.qdz2) * dfz)
            * l(t.dt_gamma_factor)
            * l(t.radius_per_fz0p)
            * l(t.ltr);
        let et0 = l(t.qez1) + l(t.qez2) * dfz + l(t.qez3) * dfz * dfz;
        let shf = shy + svy / ky;
        let br = l(t.br0) + l(t.qbz10) * by * l(t.cy);
        let dr = fz
            * ((l(t.qdz6) + l(t.qdz7) * dfz) * l(t.lres) + (l(t.qdz8) + l(t.qdz9) * dfz) * l(t.gz))
            * l(t.radius)
            * l(t.lmuy);
        // A lifted (or NaN) load: the all-zero tyre of the scalar version.
        let zero = fz.is_nan().or(fz.le(k(0.0)));
        let any_zero = zero.any();
        let z = |v: I::F| {
            if any_zero {
                zero.select(k(0.0), v).store()
            } else {
                v.store()
            }
        };
        LoadedTyres4 {
            mirrored: t.mirrored,
            zero: zero.store(),
            shx: z(shx),
            cx: z(l(t.cx)),
            dx: z(dx),
            bx: z(bx),
            ex_pos: z(ex_pos),
            ex_neg: z(ex_neg),
            svx: z(svx),
            shy: z(shy),
            svy: z(svy),
            cy: z(l(t.cy)),
            dy: z(dy),
            by: z(by),
            ey_pos: z(ey_pos),
            ey_neg: z(ey_neg),
            nx_per_slip: z((kx / dx).abs()),
            ny_per_slip: z((ky / dy).abs()),
            ky_n_rad: z(ky),
            kx_n: z(kx),
            sht: z(sht),
            bt: z(bt),
            ct: z(l(t.ct)),
            dt: z(dt),
            et0: z(et0),
            et_k: z(l(t.et_k)),
            shf: z(shf),
            br: z(br),
            dr: z(dr),
        }
    }
}

/// [`magic`] on four lanes.
#[inline(always)]
fn magic_lanes<I: Isa>(isa: I, b: I::F, c: I::F, d: I::F, e: I::F, x: I::F) -> I::F {
    let bx = b * x;
    d * fastmath::sin_lanes(
        isa,
        c * fastmath::atan_lanes(isa, bx - e * (bx - fastmath::atan_lanes(isa, bx))),
    )
}

impl LoadedTyres4 {
    /// Lane `i` as a scalar [`LoadedTyre`] (identical fields).
    pub fn lane(&self, i: usize) -> LoadedTyre {
        LoadedTyre {
            mirrored: self.mirrored.get(i),
            zero: self.zero.get(i),
            shx: self.shx.lane(i),
            cx: self.cx.lane(i),
            dx: self.dx.lane(i),
            bx: self.bx.lane(i),
            ex_pos: self.ex_pos.lane(i),
            ex_neg: self.ex_neg.lane(i),
            svx: self.svx.lane(i),
            shy: self.shy.lane(i),
            svy: self.svy.lane(i),
            cy: self.cy.lane(i),
            dy: self.dy.lane(i),
            by: self.by.lane(i),
            ey_pos: self.ey_pos.lane(i),
            ey_neg: self.ey_neg.lane(i),
            nx_per_slip: self.nx_per_slip.lane(i),
            ny_per_slip: self.ny_per_slip.lane(i),
            ky_n_rad: self.ky_n_rad.lane(i),
            kx_n: self.kx_n.lane(i),
            sht: self.sht.lane(i),
            bt: self.bt.lane(i),
            ct: self.ct.lane(i),
            dt: self.dt.lane(i),
            et0: self.et0.lane(i),
            et_k: self.et_k.lane(i),
            shf: self.shf.lane(i),
            br: self.br.lane(i),
            dr: self.dr.lane(i),
        }
    }

    /// [`LoadedTyre::fx_fy`] of the four tyres at once, bit for bit the same per lane (the
    /// branches are selects: both sides computed, the scalar one's kept).
    #[inline(always)]
    pub fn fx_fy(&self, kappa: F4, alpha_rad: F4) -> (F4, F4) {
        self.fx_fy_lanes(Base, kappa, alpha_rad)
    }

    /// [`LoadedTyres4::fx_fy`] for any lane instruction set.
    #[inline(always)]
    pub fn fx_fy_lanes<I: Isa>(&self, isa: I, kappa: I::F, alpha_rad: I::F) -> (I::F, I::F) {
        let l = |v: F4| isa.load(v);
        let mirrored = isa.load_mask(self.mirrored);
        let (svx, svy) = (l(self.svx), l(self.svy));
        let (nx_per_slip, ny_per_slip) = (l(self.nx_per_slip), l(self.ny_per_slip));
        let alpha = mirrored.negate(alpha_rad);
        let ks = kappa + l(self.shx);
        let a_s = alpha + l(self.shy);
        let nx = ks * nx_per_slip;
        let ny = a_s * ny_per_slip;
        let rho = (nx * nx + ny * ny).sqrt();
        let k_eq = ks.signum() * rho / nx_per_slip;
        let a_eq = a_s.signum() * rho / ny_per_slip;
        let zero = isa.splat(0.0);
        let ex = k_eq.ge(zero).select(l(self.ex_pos), l(self.ex_neg));
        let ey = a_eq.ge(zero).select(l(self.ey_pos), l(self.ey_neg));
        let magic_x = magic_lanes(isa, l(self.bx), l(self.cx), l(self.dx), ex, k_eq);
        let magic_y = magic_lanes(isa, l(self.by), l(self.cy), l(self.dy), ey, a_eq);
        let fx_slip = svx + magic_x * (nx.abs() / rho);
        let fy_slip = svy + magic_y * (ny.abs() / rho);
        let slipping = rho.gt(isa.splat(1e-12));
        let fx = slipping.select(fx_slip, svx);
        let fy = slipping.select(fy_slip, svy);
        let fy = mirrored.negate(fy);
        if self.zero.any() {
            let z = isa.load_mask(self.zero);
            (z.select(zero, fx), z.select(zero, fy))
        } else {
            (fx, fy)
        }
    }

    /// [`LoadedTyre::mz`] of the four tyres at once, bit for bit the same per lane.
    #[inline(always)]
    pub fn mz(&self, alpha_rad: F4, fy_n: F4) -> F4 {
        self.mz_lanes(Base, alpha_rad, fy_n)
    }

    /// [`LoadedTyres4::mz`] for any lane instruction set.
    #[inline(always)]
    pub fn mz_lanes<I: Isa>(&self, isa: I, alpha_rad: I::F, fy_n: I::F) -> I::F {
        let l = |v: F4| isa.load(v);
        let k = |v: f64| isa.splat(v);
        let mirrored = isa.load_mask(self.mirrored);
        let (bt, ct) = (l(self.bt), l(self.ct));
        let alpha = mirrored.negate(alpha_rad);
        let fy = mirrored.negate(fy_n);
        // Pneumatic trail.
        let at = alpha + l(self.sht);
        let bat = bt * at;
        let et = (l(self.et0)
            * (k(1.0) + l(self.et_k) * FRAC_2_PI * fastmath::atan_lanes(isa, bt * ct * at)))
        .min(k(1.0));
        let cos_alpha = fastmath::cos_lanes(isa, alpha);
        let trail = l(self.dt)
            * fastmath::cos_lanes(
                isa,
                ct * fastmath::atan_lanes(isa, bat - et * (bat - fastmath::atan_lanes(isa, bat))),
            )
            * cos_alpha;
        let ar = alpha + l(self.shf);
        let u = l(self.br) * ar;
        let mzr = l(self.dr) / (k(1.0) + u * u).sqrt() * cos_alpha;
        let mz = -trail * fy + mzr;
        let mz = mirrored.negate(mz);
        if self.zero.any() {
            isa.load_mask(self.zero).select(k(0.0), mz)
        } else {
            mz
        }
    }
}

/// Which slip a tyre curve sweeps.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlipKind {
    /// Slip ratio kappa [-], slip angle held.
    Longitudinal,
    /// Slip angle alpha \[rad\], slip ratio held.
    Lateral,
}

/// One row of a tyre curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CurveRow {
    /// The swept slip (kappa [-] or alpha \[rad\]).
    pub slip: f64,
    /// Longitudinal force \[N\].
    pub fx_n: f64,
    /// Lateral force \[N\].
    pub fy_n: f64,
    /// Aligning moment [N m].
    pub mz_nm: f64,
}

/// A tyre curve: `points` rows (>= 2) from `slip_min` to `slip_max` of `kind`, at load `fz_n`, with
/// the other slip held at `other_slip` (alpha \[rad\] for a longitudinal sweep, kappa otherwise).
/// Pure function, for the `sbw tyre-curve` command and for tests.
pub fn curve(
    tyre: &Tyre,
    fz_n: f64,
    kind: SlipKind,
    slip_min: f64,
    slip_max: f64,
    points: usize,
    other_slip: f64,
) -> Vec<CurveRow> {
    let n = points.max(2);
    let loaded = tyre.at_load(fz_n, 0.0);
    (0..n)
        .map(|i| {
            let slip = slip_min + (slip_max - slip_min) * i as f64 / (n - 1) as f64;
            let (kappa, alpha) = match kind {
                SlipKind::Longitudinal => (slip, other_slip),
                SlipKind::Lateral => (other_slip, slip),
            };
            let (fx_n, fy_n) = loaded.fx_fy(kappa, alpha);
            CurveRow {
                slip,
                fx_n,
                fy_n,
                mz_nm: loaded.mz(alpha, fy_n),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    //! Book-tyre checks against docs/physics.md 1.3 (independent sweep of the same data set).
    use super::*;
    use crate::params::Params;

    fn book(side: Side) -> Tyre {
        let p = Params::load("unladen").unwrap();
        Tyre::new(&p.tyre, Scaling::default(), side)
    }

    #[test]
    fn ky_of_book_tyre_matches_table_1_3() {
        let t = book(Side::Left);
        // docs/physics.md 1.3 table, |Ky| per tyre [kN/rad], given to 3 significant digits.
        for (fz, ky_k) in [
            (2000.0, 26.6),
            (2934.0, 36.8),
            (3443.0, 41.5),
            (3877.0, 45.1),
            (3971.0, 45.8),
            (4000.0, 46.0),
            (5000.0, 52.2),
            (6000.0, 56.3),
        ] {
            let ky = -t.at_load(fz, 0.0).ky_n_rad / 1000.0;
            assert!(
                (ky - ky_k).abs() < 0.051,
                "Fz {fz}: Ky {ky} kN/rad, table {ky_k}"
            );
        }
    }

    #[test]
    fn peak_fy_trail_kx_and_mux_match_table_1_3() {
        let t = book(Side::Left);
        // docs/physics.md 1.3: |Fy| peak 3312 N at 14.2 deg (alpha > 0, where SVy subtracts from
        // Dy).
        let rows = curve(&t, 3443.0, SlipKind::Lateral, 0.0, 0.5, 5001, 0.0);
        let peak = rows
            .iter()
            .min_by(|a, b| a.fy_n.total_cmp(&b.fy_n))
            .unwrap();
        assert!((peak.fy_n + 3312.0).abs() < 10.0, "peak {}", peak.fy_n);
        assert!(
            (peak.slip.to_degrees().abs() - 14.2).abs() < 0.2,
            "at {} deg",
            peak.slip.to_degrees()
        );
        let l = t.at_load(3443.0, 0.0);
        assert!((l.pneumatic_trail_m(0.0) - 0.0269).abs() < 0.0002);
        assert!((l.kx_n / 1000.0 - 71.6).abs() < 0.1, "Kx {}", l.kx_n);
        let fx_peak = curve(&t, 3443.0, SlipKind::Longitudinal, 0.0, 0.5, 5001, 0.0)
            .iter()
            .map(|r| r.fx_n)
            .fold(0.0, f64::max);
        assert!(
            (fx_peak / 3443.0 - 1.22).abs() < 0.005,
            "mu_x {}",
            fx_peak / 3443.0
        );
    }

    #[test]
    fn per_axle_lky_gives_paper_cornering_stiffness() {
        // T5: 165 kN/rad per axle at the unladen static loads (per tyre 82.5 kN/rad). The laden
        // car has the same tyres (a load does not change a tyre): its axle stiffness is what
        // the load dependence of Ky gives, and its parameter file states that value.
        let unladen = Params::load("unladen").unwrap().tyre;
        let laden = Params::load("laden").unwrap().tyre;
        assert_eq!(
            (unladen.lky_front, unladen.lky_rear),
            (laden.lky_front, laden.lky_rear),
            "one tyre in both sets"
        );
        for set in ["unladen", "laden"] {
            let p = Params::load(set).unwrap();
            let v = &p.vehicle;
            let l = v.cg_to_front_axle_m + v.cg_to_rear_axle_m;
            let fzf = v.mass_kg * v.gravity_m_s2 * v.cg_to_rear_axle_m / (2.0 * l);
            let fzr = v.mass_kg * v.gravity_m_s2 * v.cg_to_front_axle_m / (2.0 * l);
            for (axle, fz, c) in [
                (Axle::Front, fzf, v.axle_cornering_stiffness_front_n_rad),
                (Axle::Rear, fzr, v.axle_cornering_stiffness_rear_n_rad),
            ] {
                let t = Tyre::new(&p.tyre, Scaling::for_axle(&p.tyre, axle, 0.9), Side::Left);
                let ky = -t.at_load(fz, 0.0).ky_n_rad;
                assert!(
                    (2.0 * ky / c - 1.0).abs() < 2e-4,
                    "{set} {axle:?}: 2 Ky = {}",
                    2.0 * ky
                );
                if set == "unladen" {
                    assert_eq!(c, 165000.0, "T5");
                }
            }
        }
    }

    #[test]
    fn mirrored_tyre_is_the_mirror_image() {
        let l = book(Side::Left);
        let r = book(Side::Right);
        for &fz in &[2000.0, 3443.0, 6000.0] {
            for &k in &[-0.3, -0.02, 0.0, 0.05, 0.4] {
                for &a in &[-0.3, -0.05, 0.0, 0.01, 0.2] {
                    let fl = l.forces(fz, k, a);
                    let fr = r.forces(fz, k, -a);
                    assert_eq!(fl.fx_n, fr.fx_n);
                    assert_eq!(fl.fy_n, -fr.fy_n);
                    assert_eq!(fl.mz_nm, -fr.mz_nm);
                }
            }
        }
        // The offsets make a single tyre pull at zero slip; a mirrored pair cancels.
        let f = l.forces(3443.0, 0.0, 0.0).fy_n;
        assert!(f.abs() > 10.0);
        assert_eq!(f + r.forces(3443.0, 0.0, 0.0).fy_n, 0.0);
    }

    #[test]
    fn combined_slip_stays_in_the_ellipse_and_lmu_scales_the_peak() {
        let t = book(Side::Left);
        let fz = 3443.0;
        let lt = t.at_load(fz, 0.0);
        for &k in &[-0.5, -0.05, 0.0, 0.01, 0.05, 0.1, 0.3, 1.0] {
            for &a in &[-0.3, -0.1, -0.05, -0.01, 0.0, 0.02, 0.2] {
                let (fx, fy) = lt.fx_fy(k, a);
                let (fx0, fy0) = lt.pure(k, a);
                // Inside the friction ellipse around the offsets.
                let u = ((fx - lt.svx) / lt.dx).powi(2) + ((fy - lt.svy) / lt.dy).powi(2);
                assert!(u <= 1.0 + 1e-9, "k {k} a {a}: {u}");
                // Combining never adds force to either direction.
                assert!(
                    (fx - lt.svx).abs() <= (fx0 - lt.svx).abs() + 1e-6,
                    "k {k} a {a}: {fx} vs {fx0}"
                );
                assert!(
                    (fy - lt.svy).abs() <= (fy0 - lt.svy).abs() + 1e-6,
                    "k {k} a {a}: {fy} vs {fy0}"
                );
                // A spinning/locked wheel loses most of its side force.
                if k.abs() >= 0.3 && a != 0.0 && a.abs() <= 0.1 {
                    assert!(
                        (fy - lt.svy).abs() < 0.3 * (fy0 - lt.svy).abs(),
                        "k {k} a {a}: {fy} vs {fy0}"
                    );
                }
            }
        }
        // Pure slip is reproduced exactly when the other shifted slip is zero.
        for &a in &[-0.2, -0.03, 0.04, 0.3] {
            assert!((lt.fx_fy(-lt.shx, a).1 - lt.pure(-lt.shx, a).1).abs() < 1e-9);
        }
        for &k in &[-0.2, -0.03, 0.04, 0.3] {
            assert!((lt.fx_fy(k, -lt.shy).0 - lt.pure(k, -lt.shy).0).abs() < 1e-9);
        }
        let s = Scaling {
            lmuy: 0.5,
            ..Default::default()
        };
        let half = Tyre::new(&t.coeffs, s, Side::Left);
        let peak = |ty: &Tyre| {
            curve(ty, fz, SlipKind::Lateral, 0.0, -0.8, 4001, 0.0)
                .iter()
                .map(|r| r.fy_n)
                .fold(0.0, f64::max)
        };
        let ratio = peak(&half) / peak(&t);
        assert!((ratio - 0.5).abs() < 0.01, "{ratio}");
        assert_eq!(t.forces(0.0, 0.1, 0.1), TyreForces::default());
    }
    fn loaded_bits(t: &LoadedTyre) -> Vec<u64> {
        let f = [
            t.shx,
            t.cx,
            t.dx,
            t.bx,
            t.ex_pos,
            t.ex_neg,
            t.svx,
            t.shy,
            t.svy,
            t.cy,
            t.dy,
            t.by,
            t.ey_pos,
            t.ey_neg,
            t.nx_per_slip,
            t.ny_per_slip,
            t.ky_n_rad,
            t.kx_n,
            t.sht,
            t.bt,
            t.ct,
            t.dt,
            t.et0,
            t.et_k,
            t.shf,
            t.br,
            t.dr,
        ];
        let mut v: Vec<u64> = f.iter().map(|x| x.to_bits()).collect();
        v.extend([t.mirrored as u64, t.zero as u64]);
        v
    }

    #[test]
    fn four_lane_tyres_give_the_scalar_bits() {
        check_four_lane_tyres(Base);
    }

    #[cfg(all(target_arch = "x86_64", target_feature = "sse2"))]
    #[test]
    fn avx_four_lane_tyres_give_the_scalar_bits() {
        /// Compiled for AVX, as the vehicle step runs it.
        #[target_feature(enable = "avx,avx2")]
        fn run(avx: crate::lanes::Avx) {
            check_four_lane_tyres(avx);
        }
        match crate::lanes::Avx::detect() {
            // SAFETY: `avx` exists only if the CPU has AVX and AVX2.
            Some(avx) => unsafe { run(avx) },
            None => eprintln!("CPU without AVX2: AVX lanes not tested"),
        }
    }

    /// Loads, forces and aligning moments of the four-lane tyres on the lanes of `isa` against
    /// the scalar tyres, bit for bit, over random loads and slips with the special cases.
    #[inline(always)]
    fn check_four_lane_tyres<I: Isa>(isa: I) {
        use rand::{Rng, SeedableRng};
        let p = Params::load("laden").unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        for gamma in [0.0, 0.02] {
            let tyres = [
                Tyre::of_vehicle(&p, Axle::Front, Side::Left, 0.9),
                Tyre::of_vehicle(&p, Axle::Front, Side::Right, 0.9),
                Tyre::of_vehicle(&p, Axle::Rear, Side::Left, 0.6),
                Tyre::new(&p.tyre, Scaling::default(), Side::Right),
            ];
            let set = TyreSet4::new(&tyres, gamma);
            for case in 0..5000 {
                let mut fz = [0.0; 4].map(|_: f64| rng.gen_range(-500.0..9000.0));
                if case % 50 == 0 {
                    fz[case / 50 % 4] = [f64::NAN, 0.0, -0.0, 1e-300][case / 200 % 4];
                }
                let l4 = set.at_load_lanes(isa, isa.lanes(fz));
                let mut kappa = [0.0; 4].map(|_: f64| rng.gen_range(-1.0..1.0));
                let mut alpha = [0.0; 4].map(|_: f64| rng.gen_range(-0.8..0.8));
                if case % 7 == 0 {
                    // Pure slip, tiny slip and the zero-slip branch.
                    kappa[case % 4] = -l4.lane(case % 4).shx;
                    alpha[(case + 1) % 4] = 1e-14;
                    kappa[(case + 2) % 4] = f64::NAN;
                }
                let (fx, fy) = l4.fx_fy_lanes(isa, isa.lanes(kappa), isa.lanes(alpha));
                let mz = l4.mz_lanes(isa, isa.lanes(alpha), fy).to_array();
                let (fx, fy) = (fx.to_array(), fy.to_array());
                for i in 0..4 {
                    let l = tyres[i].at_load(fz[i], gamma);
                    assert_eq!(loaded_bits(&l4.lane(i)), loaded_bits(&l), "fz {}", fz[i]);
                    let (sx, sy) = l.fx_fy(kappa[i], alpha[i]);
                    assert_eq!(fx[i].to_bits(), sx.to_bits(), "{case} {i}");
                    assert_eq!(fy[i].to_bits(), sy.to_bits(), "{case} {i}");
                    let smz = l.mz(alpha[i], sy);
                    assert_eq!(mz[i].to_bits(), smz.to_bits(), "{case} {i}");
                }
            }
        }
        // The public four-lane API is the baseline path.
        let set = TyreSet4::new(
            &[Tyre::of_vehicle(&p, Axle::Front, Side::Left, 0.9); 4],
            0.0,
        );
        let fz = [3000.0, 3500.0, -1.0, 5000.0];
        assert_eq!(
            set.at_load(F4::new(fz)),
            set.at_load_lanes(Base, F4::new(fz))
        );
    }
}

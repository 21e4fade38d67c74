//! The tuning constants of straight-leg planning in one place (DESIGN 1.4): fitted on
//! `hoap1` (leg length L = thigh + shank = 0.2 m) on the default request, and scaled by
//! the robot's leg length where they are lengths or steps, so OP3 and TALOS plan with
//! the same numbers and no special gaits.
//!
//! Units: lengths as shares of the leg length L (dimensionless) unless a field says m;
//! accelerations as shares of `options.knee_accel_limit`.

/// How the Eq. 21 reach cap becomes the COG target height (`height_search: reach`,
/// and the fallback of `index`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Envelope {
    /// The morphological opening of the cap (`waist_height::opening`) with the downward
    /// acceleration bound of `straight_leg::opening_accel_limit`: exact on the cap's
    /// slopes and smooth regions, it rounds only the corners where the limiting leg
    /// changes (the double-support peak) and lets the knee stay straight wherever the
    /// cap allows.
    Opening,
    /// `straight_leg::smooth_lower_envelope` with this half-width, samples: the running
    /// minimum over +-3h then three means; on a slope it sits 3h samples' worth of the
    /// slope below the cap.
    RunningMin(usize),
}

impl Envelope {
    /// The name `metrics.height_search` gives a fallback made with this envelope
    /// (`"reach:<envelope>"`).
    pub fn name(self) -> String {
        match self {
            Envelope::Opening => "opening".to_string(),
            Envelope::RunningMin(h) => format!("running_min_{h}"),
        }
    }
}

/// The backtracking gain of the waist solve (DESIGN 1.3 step 1): the Newton step is
/// multiplied by `gain`, which starts at 1, is multiplied by `shrink` (down to `min`)
/// when the residual grew and by `grow` (up to 1) when it fell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WaistGain {
    pub shrink: f64,
    pub min: f64,
    pub grow: f64,
}

/// Every tuning constant of the waist height (DESIGN 1.4). [`TUNING`] holds the
/// defaults; the doc of each field says what it was fitted to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tuning {
    /// Distance below the highest reach at which the COG target height is capped, m
    /// (not scaled: near full reach the knee bend goes as sqrt(2 delta (L1 + L2) / (L1
    /// L2)), so 25 um leave hoap1's knee about 1.8 deg bent, inside the 2 deg of
    /// "straight" (DESIGN 2), and a longer leg less). Keeps the Eq. 21 clamp from
    /// switching on and off between neighbouring samples; at 15 um and below the hoap1
    /// default plan stops converging (ZMP error near 2 mm RMS). Default 2.5e-5.
    pub height_margin: f64,
    /// The envelopes `reach` tries in turn; the first whose loop converges (joints in
    /// their limits) gives the plan. hoap1 default request: the opening converges with
    /// each knee straight 3 times a cycle and 64 % of stance; the running minimum at h
    /// = 2 gave 1.4 spells, at h = 15 (+-225 ms) 0.6 spells. TALOS on the default
    /// request needs the running minimum (the opening leaves 0.34 mm RMS after 100
    /// iterations). Default [Opening, RunningMin(2), RunningMin(15)].
    pub envelopes: [Envelope; 3],
    /// Share of the knee angular acceleration limit that the opening lets the waist's
    /// departures from full reach use; the rest is left to the x, y motion and the
    /// loop's corrections. Default 0.4 (above about 1.0 the knee limiter cuts into the
    /// envelope and the hoap1 loop fails).
    pub knee_accel_share: f64,
    /// Largest downward acceleration of the opening's departures from full reach, share
    /// of g, whatever `knee_accel_share` x the knee limit allows: the x, y first loop
    /// corrects the ZMP as if the height were constant (Eqs. 13 to 15, A = z_c / g), so
    /// fast vertical motion is left to the loop's corrections. On hoap1's default
    /// request at `knee_accel_limit` 5000 rad/s^2 (an opening of 0.33 g) the index
    /// search's ZMP error RMS grew from 0.09 to 22 mm in 5 iterations and the plan fell
    /// back to `reach:running_min_2` (32.8 % knee saving against 49.8 %); at 2000 (0.13
    /// g) it took 51 iterations. Capped at 0.1 g both converge by the index search,
    /// 2000 in 33 iterations and 5000 in 39. Below the cap (hoap1 0.03 g, TALOS 0.06 g
    /// at the default 500 rad/s^2) it changes nothing. (`reach` there still falls back
    /// from 2000 rad/s^2 for another reason: its opening's knees then ask the knee
    /// drive for 5.45 N m against its 5.3 N m rating.) Default 0.1.
    pub opening_accel_max_g: f64,
    /// Bounds of the measured COG rise per waist rise (the legs' links rise less than
    /// the waist). Default (0.5, 1.0).
    pub cog_per_waist_range: (f64, f64),
    /// Largest change of the COG target height per iteration, share of L (a trust
    /// region: the x, y first loop assumes the height it was computed for). Default
    /// 0.02 (4 mm on hoap1: 16 iterations with the opening; 17 at 8 mm, 20 at 2 mm).
    pub max_height_step: f64,
    /// Iterations an envelope before the last gets before `reach` moves on (the
    /// request's `max_iterations` when lower). Default 40.
    pub close_envelope_max_iterations: u32,
    /// Rprop growth of a sample's search step while the sign of its field holds.
    /// Default 1.2.
    pub rprop_grow: f64,
    /// Rprop factor of a sample's search step where the sign of its field flips
    /// (the step is then skipped once, iRprop-). Default 0.5.
    pub rprop_shrink: f64,
    /// Smallest search step, share of L: below it a sample whose field still flips is
    /// at rest. Default 2.5e-5 (5 um on hoap1, below the loop's 10 um waist tolerance,
    /// so a sample at its smallest step cannot keep the loop from converging).
    pub rprop_min_step: f64,
    /// Largest search step, share of L. Default 0.02 (4 mm on hoap1, the trust region).
    pub rprop_max_step: f64,
    /// Circle points whose index is within this times step / L of the best one
    /// count as ties, and a tie goes to the highest point (`straight_leg::
    /// circle_search`; the paper's rule ii, raise the body, where the index cannot
    /// tell the points apart): a slope of KSI or KTI (lengths over L) per share of L
    /// moved, dimensionless, so a tie scales with the robot and the step. A V-shaped
    /// index of slope 1 per L rests within about (1 + this) / 2 of the final step of
    /// its minimum, and from 1 on its upward neighbour always ties, so it climbs to
    /// the cap. Default 0.5, the only value of these that keeps every figure below
    /// (`height_search_tests`, `urdf::plan_tests`; hoap1's default request with
    /// `index`, `gaitplan plan`):
    /// - 0: the KTI plan keeps a 3.63 mm ZMP error max (above DESIGN's 3 mm) at
    ///   13.52 J a cycle, and `zmp_error_threshold: 0.0005` falls back to the reach
    ///   ladder (the search does not settle within 100 iterations);
    /// - 0.3: 12.86 J, but OP3 leaning 7 deg keeps 1.5 straight spells a cycle (issue
    ///   13 asks 2) and the 0.0005 threshold falls back as at 0;
    /// - 0.5: 12.87 J, 30 iterations, KTI's waist 233 um from KSI's, the 0.0005
    ///   threshold settles in 73 iterations, a synthetic |z - Z| / L index 0.63 mm
    ///   from its minimum at most;
    /// - 0.7: the synthetic index 1.14 mm from its minimum; 1: 4.0 mm, at the cap.
    ///
    /// (Measured with the hold and rest rules of `straight_leg::StraightLegHooks`;
    /// an absolute tie of 3e-3, independent of the step, kept OP3's rolling plan at
    /// a 5.2 mm ZMP error.)
    pub circle_tie_slope: f64,
    /// Weight of the x part of Delta P_min added to the COG target's x correction.
    /// Default 0: the x part moves the COG, which the first loop (Eq. 13 to 16)
    /// immediately pulls back to the ZMP reference; the x freedom belongs to the ZMP
    /// loop. Measured on hoap1's default request (`gaitplan plan`): at 1 the index
    /// search fails after 6 iterations and `reach:opening` makes the plan; at 0.25
    /// it converges in 23 iterations but leaves a ZMP error max of 3.97 mm (above
    /// DESIGN's 3 mm; 0.25 mm at 0) and 13.29 J a cycle (12.90 J at 0).
    pub delta_p_x_weight: f64,
    /// The waist solve's backtracking gain. Default shrink 0.5, min 1/64, grow 1.5.
    pub waist_gain: WaistGain,
    /// The Eq. 19 k of the -Delta H part is this times `options.height_smoothing_k`:
    /// a lowering of Delta H at one sample then has second differences of about
    /// 2 Delta H / (k dt^2) instead of a one-sample notch. Default 1000.
    pub lowering_smoothing: f64,
    /// -Delta H acts only where the x/y first loop has settled: its sum |e_g| below
    /// this times `options.tolerance`. Default 2 (hoap1 default request: the gate
    /// opens at iteration 10, where the ZMP error left by the rise is down to 2.2 mm
    /// max; at 3 the spells fall to 2.2 a cycle, at 10 the lowering of transient
    /// errors breaks the hip roll torque limit, at 100 the spells fall to 0.5).
    pub lowering_gate: f64,
    /// Deepest accumulated -Delta H per sample, share of L. Default 0.05.
    pub lowering_max: f64,
    /// -Delta H acts again at a sample only where its last lowering, once the x/y
    /// loop settled on it, brought |e_zmp| below this share of the error it acted on;
    /// elsewhere the error is one a lower waist does not reduce (near the contact
    /// changes) and the sample is done. Default 0.9.
    pub lowering_progress: f64,
    /// Upward acceleration bound of the index search's target (a closing), share of
    /// the opening's downward bound. Default 1.
    pub closing_share: f64,
    /// `waist_roll: unload_hip`: how far, share of the swing leg's L, the rolled
    /// swing hip may be beyond its ankle's reach from the straight-stance waist (the
    /// roll's bound estimates the waist's x, y by the sway COG's). Default 1e-4 (20 um
    /// on hoap1, below the 25 um `height_margin`).
    pub roll_reach_slack: f64,
    /// `waist_roll: unload_hip`, the plateau shape (`waist_roll::RollShape`): share
    /// of the roll's window that each quintic ramp of its profile takes (0.5: one
    /// bump, no plateau). Default 0.5 (hoap1 default request, roll limit 12 deg, when
    /// this was the only shape: ramps of 0.15 to 0.35 with the amplitude they allow
    /// save 17 % instead of 14 % of the baseline's hip roll energy but the straight-leg
    /// total 18 % instead of 21 % against the fixed baseline: the shorter ramps roll
    /// the waist faster, and the swing leg's reach holds the plateau lower).
    pub roll_ramp_share: f64,
    /// `waist_roll: unload_hip`, the envelope shape: half-width of the box means of
    /// the smooth lower envelope that makes the roll from its per-sample bound (the
    /// swing leg's reach), share of the robot's pendulum time sqrt(L / g). Default
    /// 0.175 (hoap1: 0.025 s; its default request at roll limit 20 deg with the
    /// standard swing lift, `gaitplan sweep --roll-limits 0,20` before
    /// [`Tuning::roll_lift_deficit_share`]: the straight-leg plan's energy 30.8 %
    /// below the fixed-attitude 40 deg baseline and the rolling baseline's hip roll
    /// energy 23.8 % below the fixed one's, against 27.3 % and 20.0 % with the plateau
    /// shape alone; at 0.02 s, 31.9 % and 25.0 %, but the hip roll torque peaks at 2.94
    /// N m of its 3 N m effort limit where the roll sets in; at 0.01 s the plan breaks
    /// that limit, 3.03 N m. With the sooner lift, 0.15 and 0.13 make the sooner plan
    /// the dearer one. TALOS, 6 steps, 35 deg baseline: at 0.025 s the envelope rolls
    /// more than the plateau but costs 8.5 % more hip roll energy than the fixed
    /// attitude; at its own 0.047 s the plateau makes the roll, 2.9 % below).
    pub roll_smoothing: f64,
    /// Passes of the knee limiter per iteration (limit every knee, move the waist; a
    /// moved waist bends the other knee too). Default 8.
    pub knee_limiter_passes: usize,
    /// The smooth waist's blend time tau, s: where the two legs' reaches cross at a
    /// rate v, the smooth minimum's width is about tau v, so the blend lasts about
    /// tau (`straight_leg::blend_width`). Default 0.03 (hoap1's default request: 2.1
    /// spells a cycle; measured before `smooth_waist_envelope_s` existed, at 0.06 the
    /// knee torque RMS was 2 points worse and a 5e3 jerk bound gave a ZMP error of 7.8
    /// mm, and a 4-step 1 s gait settled at neither).
    pub smooth_waist_blend_s: f64,
    /// The smallest width of that blend, share of L. Default 1e-5 (2.2 um on hoap1,
    /// below the 25 um `height_margin`: at 1e-3 the blend alone bends a knee that the
    /// two reaches hold at straight past the 2 deg that counts as straight).
    pub smooth_waist_floor: f64,
    /// The smooth waist's start for its root depth: a smooth upper envelope over
    /// windows of this many seconds (running maximum over +-3 windows, then three
    /// running means), which the limiter then brings within its bounds. Default 0.02
    /// (hoap1 default request, measured before step 1 held the waist on the smooth
    /// waist's surface: 12.94 J a cycle and 36 iterations; at 0.01, 13.06 J and 32; at
    /// 0.04, 12.91 J but the footstep plan's spells fall to 1.7 a cycle).
    pub smooth_waist_envelope_s: f64,
    /// The smooth waist's last way: a blend of this width everywhere, share of L.
    /// Default 0.006 (1.4 mm on hoap1). It shapes hoap1's 4-step 1 s gait (knee jerk
    /// 4.0e3 rad/s^3) at the cost of the straight spells (1.0 a cycle): where the
    /// reaches stay close the knees stay bent by a few degrees. At 0.0015 that gait's
    /// knees left the 1e4 rad/s^3 bound (measured before `smooth_waist_envelope_s`).
    pub smooth_waist_softness: f64,
    /// The smooth waist's bounds on the square root of the search's depth below the
    /// reach, share of the knee bounds (times sqrt(c), see
    /// `straight_leg::StraightLegHooks::shape_waist`): the rest is left to the
    /// smooth minimum. Default 0.5 (hoap1 default request: knee jerk 4.8e3 rad/s^3; at
    /// 0.7 and 1.0, 7.1e3 and 9.9e3, with the knee torque RMS unchanged).
    pub smooth_waist_bound_share: f64,
    /// The share u* of a swing (of its single support) within which its foot rises by
    /// the trailing leg's reach deficit delta (`footsteps::lift_share`: the lift share
    /// is a = u* / smoothstep5^-1(delta / h), at most 0.5), dimensionless. Default 0.16,
    /// fitted on hoap1's default request, whose middle steps have delta / h = 0.32, so
    /// a = 0.40 (its first and last steps keep the one-bump profile): knee torque RMS
    /// 61.1 % below the baseline's (57.9 % with the bump on every swing), ZMP error max
    /// 1.24 mm, 2.1 spells a cycle. At 0.14 (a = 0.35) 62.1 %, but KTI and KSI plans
    /// then differ by 2.7 um only; at 0.2 (a = 0.5 with the quintic ramps) 58.9 %. OP3's
    /// scaled gait gets a = 0.39; TALOS's default gait and OP3's 0.03 m steps keep the
    /// bump (delta / h about 0.1), so their plans are unchanged.
    pub lift_deficit_share: f64,
    /// `waist_roll: unload_hip`: the share u* of [`Tuning::lift_deficit_share`] for a
    /// rolling plan's sooner swing lift (`spec::SwingPath::UnloadHip`, which also
    /// passes the stance foot closer), dimensionless. The roll cannot set in before the
    /// swing foot has risen by the trailing leg's reach deficit plus about hip spacing
    /// x sin(roll) (DESIGN 1.4a), so a sooner lift to the same swing height lets it
    /// roll longer; the planner keeps whichever path's plan costs less
    /// (`planner::plan`). Default 0.10, fitted on hoap1's default request with this
    /// lift alone, before [`Tuning::roll_swing_gap_share`] (`scripts/roll_figures.py
    /// hoap1`; middle steps a = 0.25, the roll sets in 0.145 s after lift-off instead
    /// of 0.23 s): the rolling baseline's hip roll energy 32.0 % below the
    /// fixed-attitude baseline's (23.8 % with the standard lift), the plan's total 33.8
    /// % below the fixed 40 deg baseline (30.8 %), the hip roll torque at 0.984 of its
    /// 3 N m effort limit. At 0.12: 29.4 % and 33.5 %; at 0.09: 33.3 % and 34.0 % at
    /// 0.987; at 0.08: 34.5 % and 33.7 % at 0.992; at 0.05 the plan breaks the effort
    /// limit (3.09 N m where the roll sets in). OP3's scaled gait at 0.10 breaks its
    /// knee's continuous rating (0.823 of 0.820 N m RMS) and TALOS's rolls dearer (hip
    /// roll energy 3.7 % above the fixed one's, against 2.9 % below), so both keep the
    /// standard lift.
    pub roll_lift_deficit_share: f64,
    /// `waist_roll: unload_hip`: the share of the standing gap between the two soles'
    /// inner edges (the stance foot's lateral offset from the straight swing path less
    /// the foot width) by which a rolling plan's swing path
    /// (`spec::SwingPath::UnloadHip`) passes the stance foot closer at mid-swing
    /// (`footsteps::swing_inset`), dimensionless: a shorter lateral lever of the swing
    /// leg's weight about the stance hip roll axis, and a swing hip that reaches its
    /// foot with more roll. Default 0.5: the soles pass at half their standing gap, on
    /// hoap1's default gait 8 mm of 16 mm, which leaves room for tracking error.
    /// hoap1's default request with `unload_hip` (`scripts/roll_figures.py hoap1`; the
    /// rolling baseline's hip roll energy against the fixed-attitude baseline's, and
    /// the plan's total against the fixed 40 deg baseline): at 0, 32.0 % and 33.8 %
    /// below; 0.25, 33.0 % and 34.7 % (roll up to 14.81 deg); 0.5, 33.8 % and 35.2 %
    /// (15.00 deg, the roll limit); 0.65, 34.3 % and 35.4 %; 0.75, 34.7 % and 35.6 %.
    /// At 0.5, OP3's scaled gait and TALOS keep the standard path (OP3 at 0.25-0.75
    /// too). The standard path has none: there it would change the paper's pattern and
    /// every fixed-attitude plan, and given to both paths of a rolling plan at 0.5,
    /// OP3's kept plan has no straight spell (0.0 a cycle against 1.33; 42.9 % below
    /// its baseline instead of 42.2 %).
    pub roll_swing_gap_share: f64,
}

/// The defaults, fitted on hoap1 (see each field of [`Tuning`]).
pub const TUNING: Tuning = Tuning {
    height_margin: 2.5e-5,
    envelopes: [
        Envelope::Opening,
        Envelope::RunningMin(2),
        Envelope::RunningMin(15),
    ],
    knee_accel_share: 0.4,
    opening_accel_max_g: 0.1,
    cog_per_waist_range: (0.5, 1.0),
    max_height_step: 0.02,
    close_envelope_max_iterations: 40,
    rprop_grow: 1.2,
    rprop_shrink: 0.5,
    rprop_min_step: 2.5e-5,
    rprop_max_step: 0.02,
    circle_tie_slope: 0.5,
    delta_p_x_weight: 0.0,
    waist_gain: WaistGain {
        shrink: 0.5,
        min: 1.0 / 64.0,
        grow: 1.5,
    },
    lowering_smoothing: 1000.0,
    lowering_gate: 2.0,
    lowering_max: 0.05,
    lowering_progress: 0.9,
    closing_share: 1.0,
    roll_reach_slack: 1e-4,
    roll_ramp_share: 0.5,
    roll_smoothing: 0.175,
    knee_limiter_passes: 8,
    smooth_waist_blend_s: 0.03,
    smooth_waist_floor: 1e-5,
    smooth_waist_envelope_s: 0.02,
    smooth_waist_softness: 0.006,
    smooth_waist_bound_share: 0.5,
    lift_deficit_share: 0.16,
    roll_lift_deficit_share: 0.10,
    roll_swing_gap_share: 0.5,
};

impl Default for Tuning {
    fn default() -> Self {
        TUNING
    }
}

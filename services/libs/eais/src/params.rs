//! Every threshold of the spec, with the spec's values as defaults.

use serde::{Deserialize, Serialize};

use crate::EaisError;

/// Every threshold of `specs/eais.md`; [`Default`] gives the spec's values. It is written into
/// the manifest's `params` object (spec §11). Missing keys read back as the defaults, so a
/// manifest written by another implementation that lists fewer keys still parses.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Params {
    /// Prediction horizon `H` (frames), spec notation.
    #[serde(rename = "H")]
    pub horizon: usize,
    /// Execution prefix `He` (frames), spec notation.
    #[serde(rename = "He")]
    pub prefix: usize,
    /// Frame rate of the recordings (Hz); informational, spec notation.
    pub frame_rate_hz: f64,
    /// Lag of the short displacement `d_g(t)` (frames), spec §2.
    pub displacement_lag: usize,
    /// Percentile of the dataset activity scales `Sv_g`, `Sd_g`, spec §2.
    pub scale_percentile: f64,
    /// Robot-motion onset threshold on `a_i`, spec §3.
    pub robot_onset_threshold: f64,
    /// Scene-motion onset threshold on `s`, spec §3.
    pub scene_onset_threshold: f64,
    /// Persistence of events (frames, `t..t+persistence-1`), spec §3.
    pub persistence: usize,
    /// Refractory interval of onsets and group changes (frames), spec §3.
    pub refractory: usize,
    /// Merge window: events at most this many frames after a cluster's first event join it, spec §3.
    pub merge_window: usize,
    /// Suppression window: an event is removed when a higher-priority one follows 1..=this many
    /// frames after it, spec §3.
    pub suppress_window: usize,
    /// Lower percentile of the coordinate scales, spec §4.
    pub coord_percentile_low: f64,
    /// Upper percentile of the coordinate scales, spec §4.
    pub coord_percentile_high: f64,
    /// Floor `eps_base`, spec §5.
    pub eps_base: f64,
    /// Floor `eps_body`, spec §5.
    pub eps_body: f64,
    /// Floor `eps_hands`, spec §5.
    pub eps_hands: f64,
    /// Floor `eps_scene`, spec §5.
    pub eps_scene: f64,
    /// The target is the first event at or after `t + this`, spec §6.
    pub target_min_offset: usize,
    /// Target offset when no event follows, spec §6.
    pub target_default_offset: usize,
    /// Cap of the target offset, spec §6.
    pub target_max_offset: usize,
    /// Absolute floor of the active-set threshold on `γ_g`, spec §6.
    pub active_min: f64,
    /// Relative factor of the active-set threshold (`·max γ`), spec §6.
    pub active_relative: f64,
    /// Spacing of the prefix checkpoints `t + step·b` (frames), spec §6.
    pub checkpoint_step: usize,
    /// Number of checkpoint steps (`b = 1..=this`), spec §6.
    pub checkpoints: usize,
    /// Floor of the monotonicity tolerance `η`, spec §6.
    pub eta_min: f64,
    /// Relative factor of `η` (`·ℓ_0`), spec §6.
    pub eta_relative: f64,
    /// Floor of the denominator of `n`, spec §6.
    pub net_denominator_floor: f64,
    /// Clip bound of `n`, spec §6.
    pub net_clip: f64,
    /// Idle threshold on `a_i` for the run `L` and the resume start, spec §6 and §8.
    pub idle_threshold: f64,
    /// Activity threshold of `R` and of the resume run, spec §6 and §8.
    pub resume_threshold: f64,
    /// `R` looks at `t..t+this-1`, spec §6.
    pub reaction_frames: usize,
    /// Weight of the consistency term of `s`, spec §6.
    pub s_weight_q: f64,
    /// Weight of the net-progress term of `s`, spec §6.
    pub s_weight_n: f64,
    /// Weight of the idle term of `s`, spec §6.
    pub s_weight_idle: f64,
    /// Net-progress normalizer of `s` (`n / this`), spec §6.
    pub s_net_scale: f64,
    /// Idle normalizer of `s` (`L / this`), spec §6.
    pub s_idle_scale: f64,
    /// Continuous progress needs `q >= this`, spec §6 (also the generic transition, §7).
    pub min_consistency: f64,
    /// Continuous progress needs `n >= this`, spec §6.
    pub cont_min_net: f64,
    /// Continuous progress needs `L <= this`, spec §6 (also §7).
    pub max_idle_run: usize,
    /// `b_cont = this + cont_gain · s`, spec §6.
    pub cont_base: f64,
    /// `b_cont = cont_base + this · s`, spec §6.
    pub cont_gain: f64,
    /// Alignment window start: `t + this <= te`, spec §7.
    pub align_min: usize,
    /// Alignment window end: `te <= t + this`, spec §7.
    pub align_max: usize,
    /// Generic transitions need `n >= this`, spec §7.
    pub trans_min_net: f64,
    /// `b_trans = this + trans_gain · s` for generic transitions, spec §7.
    pub trans_base: f64,
    /// `b_trans = trans_base + this · s` for generic transitions, spec §7.
    pub trans_gain: f64,
    /// `b_trans = this + contact_gain · s` for contact transitions, spec §7.
    pub contact_base: f64,
    /// `b_trans = contact_base + this · s` for contact transitions, spec §7.
    pub contact_gain: f64,
    /// A contact transition also qualifies when `Δ_hands >= this`, spec §7.
    pub contact_hands_delta: f64,
    /// A contact transition also qualifies when `Δ_scene >= this`, spec §7.
    pub contact_scene_delta: f64,
    /// Minimum run of `a_i >= resume_threshold` inside the prefix for resume context, spec §8.
    pub resume_run: usize,
    /// `w_prog` of a resume-context candidate (`·U`), spec §9.
    pub resume_weight: f64,
    /// `w_int` of a qualified acquisition transition, spec §9.
    pub int_acquisition: f64,
    /// `w_int` of a qualified release transition, spec §9.
    pub int_release: f64,
    /// `w_int` of a pre-contact lead, spec §9.
    pub int_lead: f64,
    /// `w_int` of a qualified generic transition, spec §9.
    pub int_transition: f64,
    /// `w_int` of anything else, spec §9.
    pub int_other: f64,
    /// Largest multiplicity of a start, spec §10.
    pub max_multiplicity: u32,
    /// Resume draws target `round_half_even(this · M)`, spec §10.2.
    pub resume_target: f64,
    /// Resume draws cap `floor(this · M)`, spec §10.2.
    pub resume_cap: f64,
    /// Tempering step of `α` from 1 down to 0, spec §10.3.
    pub alpha_step: f64,
    /// ESS-fraction bar, spec §10.3.
    pub ess_bar: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            horizon: 40,
            prefix: 20,
            frame_rate_hz: 50.0,
            displacement_lag: 5,
            scale_percentile: 90.0,
            robot_onset_threshold: 0.40,
            scene_onset_threshold: 0.45,
            persistence: 3,
            refractory: 25,
            merge_window: 3,
            suppress_window: 10,
            coord_percentile_low: 5.0,
            coord_percentile_high: 95.0,
            eps_base: 0.015,
            eps_body: 0.040,
            eps_hands: 0.010,
            eps_scene: 0.010,
            target_min_offset: 5,
            target_default_offset: 80,
            target_max_offset: 100,
            active_min: 0.25,
            active_relative: 0.30,
            checkpoint_step: 5,
            checkpoints: 4,
            eta_min: 0.01,
            eta_relative: 0.02,
            net_denominator_floor: 1e-6,
            net_clip: 2.0,
            idle_threshold: 0.22,
            resume_threshold: 0.25,
            reaction_frames: 4,
            s_weight_q: 0.45,
            s_weight_n: 0.40,
            s_weight_idle: 0.15,
            s_net_scale: 0.35,
            s_idle_scale: 8.0,
            min_consistency: 0.75,
            cont_min_net: 0.08,
            max_idle_run: 5,
            cont_base: 0.20,
            cont_gain: 0.80,
            align_min: 4,
            align_max: 16,
            trans_min_net: 0.04,
            trans_base: 0.85,
            trans_gain: 0.15,
            contact_base: 0.95,
            contact_gain: 0.05,
            contact_hands_delta: 0.010,
            contact_scene_delta: 0.010,
            resume_run: 5,
            resume_weight: 0.06,
            int_acquisition: 8.0,
            int_release: 6.0,
            int_lead: 3.0,
            int_transition: 1.25,
            int_other: 1.0,
            max_multiplicity: 8,
            resume_target: 0.0075,
            resume_cap: 0.01,
            alpha_step: 0.05,
            ess_bar: 0.20,
        }
    }
}

impl Params {
    /// The group floors `eps_g` in the order base, body, hands, scene (spec §5).
    pub(crate) fn eps(&self) -> [f64; 4] {
        [self.eps_base, self.eps_body, self.eps_hands, self.eps_scene]
    }

    /// The tempering schedule of spec §10.3: `α_k = (S - k) / S` for `k = 0..=S`, with
    /// `S = round(1 / alpha_step)` (21 values 1.00, 0.95, ..., 0.00 by default). Computing
    /// each `α` as a quotient of integers gives the double nearest to the decimal value, the
    /// same as Python's `round(1 - 0.05 k, 2)`.
    pub(crate) fn alphas(&self) -> impl Iterator<Item = f64> {
        let steps = (1.0 / self.alpha_step).round() as u32;
        (0..=steps).map(move |k| f64::from(steps - k) / f64::from(steps))
    }

    /// Checks that the window geometry stays inside an eligible episode and that every
    /// threshold is usable.
    pub fn validate(&self) -> Result<(), EaisError> {
        let fail = |what: &str| Err(EaisError::InvalidParams(what.to_owned()));
        if self.horizon < 2 {
            return fail("H must be at least 2");
        }
        if self.prefix == 0 || self.prefix >= self.horizon {
            return fail("He must be in 1..H");
        }
        if self.checkpoints == 0 || self.checkpoint_step * self.checkpoints > self.prefix {
            return fail("checkpoint_step * checkpoints must be in 1..=He");
        }
        if self.reaction_frames == 0 || self.reaction_frames > self.horizon {
            return fail("reaction_frames must be in 1..=H");
        }
        if self.persistence == 0 {
            return fail("persistence must be at least 1");
        }
        if self.align_min > self.align_max {
            return fail("align_min must not exceed align_max");
        }
        if self.max_multiplicity == 0 {
            return fail("max_multiplicity must be at least 1");
        }
        if !(self.alpha_step > 0.0 && self.alpha_step <= 1.0) {
            return fail("alpha_step must be in (0, 1]");
        }
        let percentiles = [
            self.scale_percentile,
            self.coord_percentile_low,
            self.coord_percentile_high,
        ];
        if percentiles.iter().any(|p| !(0.0..=100.0).contains(p)) {
            return fail("percentiles must be in 0..=100");
        }
        let floats = [
            self.frame_rate_hz,
            self.robot_onset_threshold,
            self.scene_onset_threshold,
            self.eps_base,
            self.eps_body,
            self.eps_hands,
            self.eps_scene,
            self.active_min,
            self.active_relative,
            self.eta_min,
            self.eta_relative,
            self.net_denominator_floor,
            self.net_clip,
            self.idle_threshold,
            self.resume_threshold,
            self.s_weight_q,
            self.s_weight_n,
            self.s_weight_idle,
            self.s_net_scale,
            self.s_idle_scale,
            self.min_consistency,
            self.cont_min_net,
            self.cont_base,
            self.cont_gain,
            self.trans_min_net,
            self.trans_base,
            self.trans_gain,
            self.contact_base,
            self.contact_gain,
            self.contact_hands_delta,
            self.contact_scene_delta,
            self.resume_weight,
            self.int_acquisition,
            self.int_release,
            self.int_lead,
            self.int_transition,
            self.int_other,
            self.resume_target,
            self.resume_cap,
            self.ess_bar,
        ];
        if floats.iter().any(|x| !x.is_finite()) {
            return fail("every threshold must be finite");
        }
        if self.eps().iter().any(|&e| e <= 0.0) {
            return fail("the floors eps_g must be positive");
        }
        if self.net_denominator_floor <= 0.0 || self.s_net_scale <= 0.0 || self.s_idle_scale <= 0.0
        {
            return fail("normalizers must be positive");
        }
        Ok(())
    }
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_alphas_are_the_21_values() {
        let p = Params::default();
        p.validate().unwrap();
        let alphas: Vec<f64> = p.alphas().collect();
        assert_eq!(alphas.len(), 21);
        assert_eq!(alphas[0], 1.0);
        assert_eq!(alphas[1], 0.95);
        assert_eq!(alphas[3], 0.85);
        assert_eq!(alphas[20], 0.0);
    }

    #[test]
    fn params_serialize_with_spec_names_and_missing_keys_default() {
        let json = serde_json::to_value(Params::default()).unwrap();
        assert_eq!(json["H"], 40);
        assert_eq!(json["He"], 20);
        let back: Params = serde_json::from_str(r#"{"H": 40, "He": 20}"#).unwrap();
        assert_eq!(back, Params::default());
    }

    #[test]
    fn invalid_geometry_is_refused() {
        let p = Params {
            prefix: 40,
            ..Params::default()
        };
        assert!(matches!(p.validate(), Err(EaisError::InvalidParams(_))));
    }
}

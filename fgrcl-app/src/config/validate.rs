//! The checks a configuration's types do not make.

use super::*;

impl Config {
    /// Checks values the types do not, naming the first bad one: the source's section, each
    /// section of this file, then the plugins named (built once here so that a run cannot
    /// fail later) and the checks other modules registered ([`Check`]).
    pub fn validate(&self) -> Result<(), ConfigError> {
        let source = self.source()?;
        self.front_end.check()?;
        self.association.check()?;
        if let (StateKind::Pose3, Some(f)) = (self.back_end.state, source.known_map_field()) {
            return Err(field(
                format!("source.{}.{f}", self.source.kind),
                "the known map (range_bearing_landmark2) needs back_end.state = \"pose2\"",
            ));
        }
        self.back_end.check()?;
        let robots = Robots(source.robots());
        if robots.0 == 0 {
            return Err(field(
                format!("source.{}", self.source.kind),
                "the source has no robots",
            ));
        }
        self.team.check(robots)?;
        self.communication.check(robots)?;
        for (i, f) in self.faults.iter().enumerate() {
            f.check(&format!("faults[{i}]"), robots)?;
        }
        fg_assoc::build_associator(&self.association.method, &self.association.settings)
            .map_err(|e| plugin_error("association", "settings", e))?;
        fg_solvers::build_solver(&self.back_end.solver, &self.back_end.settings)
            .map_err(|e| plugin_error("back_end", "settings", e))?;
        let mut checks: Vec<&Check> = fg_core::inventory::iter::<Check>().collect();
        checks.sort_by_key(|c| c.section);
        for c in checks {
            (c.check)(self)?;
        }
        Ok(())
    }
}

/// The source's robots, `0..n` (the range written half-open).
#[derive(Clone, Copy)]
struct Robots(usize);

impl Robots {
    fn check(self, path: String, r: usize) -> Result<(), ConfigError> {
        match r < self.0 {
            true => Ok(()),
            false => Err(field(
                path,
                format!(
                    "robot {r} does not exist (the source's robots are 0..{})",
                    self.0
                ),
            )),
        }
    }
}

/// `[start, end)` seconds, finite and in order.
fn check_interval(path: String, start: f64, end: f64) -> Result<(), ConfigError> {
    match start.is_finite() && end.is_finite() && start <= end {
        true => Ok(()),
        false => Err(field(
            path,
            format!("needs finite start <= end, got [{start}, {end})"),
        )),
    }
}

impl FrontEndConfig {
    fn check(&self) -> Result<(), ConfigError> {
        if self.keyframe_every == 0 {
            return Err(field("front_end.keyframe_every", "must be at least 1"));
        }
        let g = self.landmark_gate;
        if !(g.is_finite() && g > 0.0 && g <= 1.0) {
            return Err(field(
                "front_end.landmark_gate",
                format!("must be in (0, 1], got {g}"),
            ));
        }
        let indexed = |name: &'static str, v: &[f64]| {
            let v: Vec<(String, f64)> = v
                .iter()
                .enumerate()
                .map(|(i, s)| (format!("front_end.{name}[{i}]"), *s))
                .collect();
            v
        };
        let sigmas = indexed("start_prior_sigmas", &self.start_prior_sigmas)
            .into_iter()
            .chain(indexed(
                "odometry_scale_sigmas",
                &self.odometry_scale_sigmas,
            ))
            .chain([(
                "front_end.out_of_plane_sigma".to_string(),
                self.out_of_plane_sigma,
            )]);
        for (path, s) in sigmas {
            check_sigma(&path, s).map_err(|e| field(e.path, e.message))?;
        }
        Ok(())
    }
}

impl AssociationConfig {
    fn check(&self) -> Result<(), ConfigError> {
        for (name, p) in [("p_d", self.p_d), ("p_g", self.p_g)] {
            if !(p.is_finite() && p > 0.0 && p <= 1.0) {
                return Err(field(
                    format!("association.{name}"),
                    format!("must be in (0, 1], got {p}"),
                ));
            }
        }
        for (name, v) in [
            ("clutter_density", self.clutter_density),
            ("fov_margin_sigmas", self.fov_margin_sigmas + 1.0),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(field(
                    format!("association.{name}"),
                    "must be finite and positive",
                ));
            }
        }
        if !(0.0..1.0).contains(&self.min_weight) {
            return Err(field(
                "association.min_weight",
                format!("must be in [0, 1), got {}", self.min_weight),
            ));
        }
        self.clutter_tracks.check()
    }
}

impl ClutterTrackConfig {
    fn check(&self) -> Result<(), ConfigError> {
        let at = |name: &str| format!("association.clutter_tracks.{name}");
        if self.confirm_hits == 0 || self.max_age_steps == 0 {
            return Err(field(
                at(if self.confirm_hits == 0 {
                    "confirm_hits"
                } else {
                    "max_age_steps"
                }),
                "must be at least 1",
            ));
        }
        if !(1..=4096).contains(&self.max_tracks) {
            return Err(field(
                at("max_tracks"),
                format!("must be in [1, 4096], got {}", self.max_tracks),
            ));
        }
        if !(self.merge_gate > 0.0 && self.merge_gate < 1.0) {
            return Err(field(
                at("merge_gate"),
                format!("must be in (0, 1), got {}", self.merge_gate),
            ));
        }
        for (name, v) in [
            ("growth_sigma", self.growth_sigma),
            ("mate_radius", self.mate_radius),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(field(at(name), "must be finite and at least 0"));
            }
        }
        Ok(())
    }
}

impl BackEndConfig {
    fn check(&self) -> Result<(), ConfigError> {
        if self.window == 0 {
            return Err(field("back_end.window", "must be at least 1 keyframe"));
        }
        self.incremental
            .validate()
            .map_err(|e| field("back_end.incremental", e))?;
        if self.smoother == SmootherKind::Incremental && !self.marginalize {
            return Err(field(
                "back_end.marginalize",
                "the incremental smoother always marginalises (smoother = \"incremental\")",
            ));
        }
        Ok(())
    }
}

impl TeamConfig {
    fn check(&self, robots: Robots) -> Result<(), ConfigError> {
        let name_ok = |ch: char| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_';
        if self.name.is_empty() || self.name.len() > 64 || !self.name.chars().all(name_ok) {
            return Err(field(
                "team.name",
                "must be 1-64 characters of letters, digits, '-' and '_' (it is part of Zenoh keys)",
            ));
        }
        if !self.start_poses.is_empty() && self.start_poses.len() != robots.0 {
            return Err(field(
                "team.start_poses",
                format!(
                    "needs one pose per robot ({}), got {}",
                    robots.0,
                    self.start_poses.len()
                ),
            ));
        }
        for (i, p) in self.start_poses.iter().enumerate() {
            if !p.iter().all(|v| v.is_finite()) {
                return Err(field(
                    format!("team.start_poses[{i}]"),
                    format!("must be finite, got {p:?}"),
                ));
            }
        }
        Ok(())
    }
}

impl CommunicationConfig {
    fn check(&self, robots: Robots) -> Result<(), ConfigError> {
        if !(0.0..1.0).contains(&self.loss_probability) {
            return Err(field(
                "communication.loss_probability",
                format!("must be in [0, 1), got {}", self.loss_probability),
            ));
        }
        for (i, o) in self.outages.iter().enumerate() {
            robots.check(format!("communication.outages[{i}].robot"), o.robot)?;
            check_interval(format!("communication.outages[{i}]"), o.start, o.end)?;
        }
        for (i, p) in self.partitions.iter().enumerate() {
            let mut seen = vec![false; robots.0];
            for (g, group) in p.groups.iter().enumerate() {
                for (j, &r) in group.iter().enumerate() {
                    let path = format!("communication.partitions[{i}].groups[{g}][{j}]");
                    robots.check(path.clone(), r)?;
                    if std::mem::replace(&mut seen[r], true) {
                        return Err(field(path, format!("robot {r} is in two groups")));
                    }
                }
            }
            check_interval(format!("communication.partitions[{i}]"), p.start, p.end)?;
        }
        Ok(())
    }
}

impl Fault {
    fn check(&self, path: &str, robots: Robots) -> Result<(), ConfigError> {
        let (listed, start, end): (Vec<(String, usize)>, f64, f64) = match self {
            Fault::SensorOff {
                robots: rs,
                start,
                end,
                ..
            }
            | Fault::ClutterBurst {
                robots: rs,
                start,
                end,
                ..
            } => {
                let listed = rs.iter().enumerate();
                let listed = listed.map(|(j, &r)| (format!("{path}.robots[{j}]"), r));
                (listed.collect(), *start, *end)
            }
            Fault::Leave { robot, start, end } => {
                (vec![(format!("{path}.robot"), *robot)], *start, *end)
            }
        };
        for (p, r) in listed {
            robots.check(p, r)?;
        }
        check_interval(path.to_string(), start, end)
    }
}

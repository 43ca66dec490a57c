//! The checks a configuration's types do not make.

use super::*;

impl Config {
    /// Checks values the types do not, naming the first bad one.
    pub fn validate(&self) -> Result<(), ConfigError> {
        crate::scenario::SourcePlugin::find(&self.source.kind)
            .map_err(|e| field("source.kind", e.to_string()))?;
        let (name, check) = match self.source.kind.as_str() {
            "mrclam" => ("mrclam", self.source.mrclam.validate()),
            "simulation" => ("simulation", self.source.simulation.validate()),
            _ => ("settings", Ok(())),
        };
        check.map_err(|e| field(format!("source.{name}.{}", e.path), e.message))?;
        let fe = &self.front_end;
        if fe.keyframe_every == 0 {
            return Err(field("front_end.keyframe_every", "must be at least 1"));
        }
        let sigmas = fe
            .start_prior_sigmas
            .iter()
            .enumerate()
            .map(|(i, s)| (format!("front_end.start_prior_sigmas[{i}]"), *s));
        let scale = fe
            .odometry_scale_sigmas
            .iter()
            .enumerate()
            .map(|(i, s)| (format!("front_end.odometry_scale_sigmas[{i}]"), *s));
        let oop = std::iter::once((
            "front_end.out_of_plane_sigma".to_string(),
            fe.out_of_plane_sigma,
        ));
        for (path, s) in sigmas.chain(scale).chain(oop) {
            check_sigma(&path, s).map_err(|e| field(e.path, e.message))?;
        }
        let a = &self.association;
        for (name, p, lo_open) in [("p_d", a.p_d, true), ("p_g", a.p_g, true)] {
            if !(p.is_finite() && (p > 0.0 || !lo_open) && p <= 1.0) {
                return Err(field(
                    format!("association.{name}"),
                    format!("must be in (0, 1], got {p}"),
                ));
            }
        }
        for (name, v) in [
            ("clutter_density", a.clutter_density),
            ("fov_margin_sigmas", a.fov_margin_sigmas + 1.0),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(field(
                    format!("association.{name}"),
                    "must be finite and positive",
                ));
            }
        }
        if !(0.0..1.0).contains(&a.min_weight) {
            return Err(field(
                "association.min_weight",
                format!("must be in [0, 1), got {}", a.min_weight),
            ));
        }
        if !(fe.out_of_plane_sigma.is_finite() && fe.out_of_plane_sigma > 0.0) {
            return Err(field(
                "front_end.out_of_plane_sigma",
                format!("must be finite and positive, got {}", fe.out_of_plane_sigma),
            ));
        }
        if self.back_end.state == StateKind::Pose3
            && self.source.kind == "mrclam"
            && self.source.mrclam.landmarks == crate::scenario::mrclam::LandmarkUse::Map
        {
            return Err(field(
                "source.mrclam.landmarks",
                "the known map (range_bearing_landmark2) needs back_end.state = \"pose2\"",
            ));
        }
        if self.back_end.window == 0 {
            return Err(field("back_end.window", "must be at least 1 keyframe"));
        }
        self.back_end
            .incremental
            .validate()
            .map_err(|e| field("back_end.incremental", e))?;
        if self.back_end.smoother == SmootherKind::Incremental && !self.back_end.marginalize {
            return Err(field(
                "back_end.marginalize",
                "the incremental smoother always marginalises (smoother = \"incremental\")",
            ));
        }
        let c = &self.communication;
        if !(0.0..1.0).contains(&c.loss_probability) {
            return Err(field(
                "communication.loss_probability",
                format!("must be in [0, 1), got {}", c.loss_probability),
            ));
        }
        let robots = self.robots();
        let check_interval = |path: String, start: f64, end: f64| {
            if !(start.is_finite() && end.is_finite() && start <= end) {
                Err(field(
                    path,
                    format!("needs finite start <= end, got [{start}, {end})"),
                ))
            } else {
                Ok(())
            }
        };
        let check_robot = |path: String, r: usize| {
            if r >= robots {
                Err(field(
                    path,
                    format!("robot {r} does not exist (robots are 0..{})", robots - 1),
                ))
            } else {
                Ok(())
            }
        };
        let t = &self.team;
        if t.name.is_empty()
            || t.name.len() > 64
            || !t
                .name
                .chars()
                .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_')
        {
            return Err(field(
                "team.name",
                "must be 1-64 characters of letters, digits, '-' and '_' (it is part of Zenoh keys)",
            ));
        }
        if !t.start_poses.is_empty() && robots != usize::MAX && t.start_poses.len() != robots {
            return Err(field(
                "team.start_poses",
                format!(
                    "needs one pose per robot ({robots}), got {}",
                    t.start_poses.len()
                ),
            ));
        }
        for (i, p) in t.start_poses.iter().enumerate() {
            if !p.iter().all(|v| v.is_finite()) {
                return Err(field(
                    format!("team.start_poses[{i}]"),
                    format!("must be finite, got {p:?}"),
                ));
            }
        }
        for (i, o) in c.outages.iter().enumerate() {
            check_robot(format!("communication.outages[{i}].robot"), o.robot)?;
            check_interval(format!("communication.outages[{i}]"), o.start, o.end)?;
        }
        for (i, p) in c.partitions.iter().enumerate() {
            let mut seen = vec![false; robots];
            for (g, group) in p.groups.iter().enumerate() {
                for (j, &r) in group.iter().enumerate() {
                    let path = format!("communication.partitions[{i}].groups[{g}][{j}]");
                    check_robot(path.clone(), r)?;
                    if std::mem::replace(&mut seen[r], true) {
                        return Err(field(path, format!("robot {r} is in two groups")));
                    }
                }
            }
            check_interval(format!("communication.partitions[{i}]"), p.start, p.end)?;
        }
        for (i, f) in self.faults.iter().enumerate() {
            let p = format!("faults[{i}]");
            match f {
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
                    for (j, &r) in rs.iter().enumerate() {
                        check_robot(format!("{p}.robots[{j}]"), r)?;
                    }
                    check_interval(p.clone(), *start, *end)?;
                }
                Fault::Leave { robot, start, end } => {
                    check_robot(format!("{p}.robot"), *robot)?;
                    check_interval(p.clone(), *start, *end)?;
                }
            }
        }
        // The plugins: names and settings, built once here so that a run cannot fail later.
        crate::estimator::frontend::FrontEnd::new(self, &self.nominal_noise()).map(|_| ())?;
        fg_assoc::build_associator(&a.method, &a.settings)
            .map_err(|e| plugin_error("association", "settings", e))?;
        fg_solvers::build_solver(&self.back_end.solver, &self.back_end.settings)
            .map_err(|e| plugin_error("back_end", "settings", e))?;
        Ok(())
    }
}

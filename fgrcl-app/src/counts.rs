//! Every measurement and message ends in one counted outcome ([`Outcome`]); the counts are
//! kept under the outcomes' names, as `summary.json` shows them.

use std::collections::BTreeMap;

use serde::Serialize;

macro_rules! outcomes {
    ($($v:ident = $name:literal,)*) => {
        /// What a measurement or message ended as; [`Outcome::name`] is its key in the counts
        /// (`uwb.rejected.late`: the stream, then `used`, `input` or why it was not used).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
        pub enum Outcome {
            $($v,)*
        }

        impl Outcome {
            /// Every outcome.
            pub const ALL: &'static [Outcome] = &[$(Outcome::$v,)*];

            /// The key in the counts.
            pub fn name(self) -> &'static str {
                match self {
                    $(Outcome::$v => $name,)*
                }
            }
        }
    };
}

outcomes! {
    DetectionGatedOut = "detection.gated_out",
    DetectionInput = "detection.input",
    DetectionRejectedAfterLastKeyframe = "detection.rejected.after_last_keyframe",
    DetectionRejectedAsClutter = "detection.rejected.as_clutter",
    DetectionRejectedAssociationFailed = "detection.rejected.association_failed",
    DetectionRejectedBetweenKeyframes = "detection.rejected.between_keyframes",
    DetectionRejectedClutterTrack = "detection.rejected.clutter_track",
    DetectionRejectedDisabled = "detection.rejected.disabled",
    DetectionRejectedLate = "detection.rejected.late",
    DetectionRejectedNoCovariance = "detection.rejected.no_covariance",
    DetectionRejectedNoTargetInView = "detection.rejected.no_target_in_view",
    DetectionRejectedNodeDown = "detection.rejected.node_down",
    DetectionRejectedOutOfOrder = "detection.rejected.out_of_order",
    DetectionRejectedPendingAtEnd = "detection.rejected.pending_at_end",
    DetectionRejectedRelocalizing = "detection.rejected.relocalizing",
    DetectionRejectedSelf = "detection.rejected.self",
    DetectionRejectedSensorOff = "detection.rejected.sensor_off",
    DetectionRejectedUnknownBarcode = "detection.rejected.unknown_barcode",
    DetectionValidated = "detection.validated",
    DetectionFactorsAdded = "detection_factors.added",
    EstimatorInsertFailed = "estimator.insert_failed",
    EstimatorMarginalizationFailed = "estimator.marginalization_failed",
    EstimatorRelocalized = "estimator.relocalized",
    EstimatorSensorTimeout = "estimator.sensor_timeout",
    LandmarkInput = "landmark.input",
    LandmarkRejectedAfterLastKeyframe = "landmark.rejected.after_last_keyframe",
    LandmarkRejectedBetweenKeyframes = "landmark.rejected.between_keyframes",
    LandmarkRejectedDisabled = "landmark.rejected.disabled",
    LandmarkRejectedGatedOut = "landmark.rejected.gated_out",
    LandmarkRejectedIgnored = "landmark.rejected.ignored",
    LandmarkRejectedLate = "landmark.rejected.late",
    LandmarkRejectedNodeDown = "landmark.rejected.node_down",
    LandmarkRejectedNotInMap = "landmark.rejected.not_in_map",
    LandmarkRejectedOutOfOrder = "landmark.rejected.out_of_order",
    LandmarkRejectedPendingAtEnd = "landmark.rejected.pending_at_end",
    LandmarkRejectedRelocalizing = "landmark.rejected.relocalizing",
    LandmarkRejectedSensorOff = "landmark.rejected.sensor_off",
    LandmarkUsed = "landmark.used",
    MessageDroppedLoss = "message.dropped.loss",
    MessageDroppedOutage = "message.dropped.outage",
    MessageDroppedPartition = "message.dropped.partition",
    MessageDuplicate = "message.duplicate",
    MessageInput = "message.input",
    MessagePendingAtEnd = "message.pending_at_end",
    MessageRejectedDetectionKind = "message.rejected.detection_kind",
    MessageRejectedInconsistent = "message.rejected.inconsistent",
    MessageRejectedMalformed = "message.rejected.malformed",
    MessageRejectedNonFinite = "message.rejected.non_finite",
    MessageRejectedNotInRoster = "message.rejected.not_in_roster",
    MessageRejectedOld = "message.rejected.old",
    MessageRejectedOtherTeam = "message.rejected.other_team",
    MessageRejectedOwn = "message.rejected.own",
    MessageRejectedSchema = "message.rejected.schema",
    MessageRejectedTooLarge = "message.rejected.too_large",
    MessageUsed = "message.used",
    OdometryInput = "odometry.input",
    OdometryRejectedAfterLastKeyframe = "odometry.rejected.after_last_keyframe",
    OdometryRejectedBetweenKeyframes = "odometry.rejected.between_keyframes",
    OdometryRejectedDisabled = "odometry.rejected.disabled",
    OdometryRejectedLate = "odometry.rejected.late",
    OdometryRejectedNodeDown = "odometry.rejected.node_down",
    OdometryRejectedOutOfOrder = "odometry.rejected.out_of_order",
    OdometryRejectedRelocalizing = "odometry.rejected.relocalizing",
    OdometryRejectedSensorOff = "odometry.rejected.sensor_off",
    OdometryUsed = "odometry.used",
    ReceivedDetectionRejectedLate = "received.detection.rejected.late",
    ReceivedDetectionRejectedPendingAtEnd = "received.detection.rejected.pending_at_end",
    ReceivedDetectionUsed = "received.detection.used",
    ReceivedGap = "received.gap",
    ReceivedOdometryUsed = "received.odometry.used",
    ReceivedRejoin = "received.rejoin",
    ReceivedUwbRejectedLate = "received.uwb.rejected.late",
    ReceivedUwbRejectedPendingAtEnd = "received.uwb.rejected.pending_at_end",
    ReceivedUwbUsed = "received.uwb.used",
    SensorAccepted = "sensor.accepted",
    SensorInput = "sensor.input",
    SensorRejectedDetectionKind = "sensor.rejected.detection_kind",
    SensorRejectedInconsistent = "sensor.rejected.inconsistent",
    SensorRejectedMalformed = "sensor.rejected.malformed",
    SensorRejectedNonFinite = "sensor.rejected.non_finite",
    SensorRejectedNotInRoster = "sensor.rejected.not_in_roster",
    SensorRejectedOtherTeam = "sensor.rejected.other_team",
    SensorRejectedOwn = "sensor.rejected.own",
    SensorRejectedSchema = "sensor.rejected.schema",
    SensorRejectedTooLarge = "sensor.rejected.too_large",
    SensorRejectedUnknownKey = "sensor.rejected.unknown_key",
    UwbInput = "uwb.input",
    UwbRejectedAfterLastKeyframe = "uwb.rejected.after_last_keyframe",
    UwbRejectedBetweenKeyframes = "uwb.rejected.between_keyframes",
    UwbRejectedDisabled = "uwb.rejected.disabled",
    UwbRejectedLate = "uwb.rejected.late",
    UwbRejectedNodeDown = "uwb.rejected.node_down",
    UwbRejectedNotSynchronous = "uwb.rejected.not_synchronous",
    UwbRejectedOutOfOrder = "uwb.rejected.out_of_order",
    UwbRejectedPendingAtEnd = "uwb.rejected.pending_at_end",
    UwbRejectedRelocalizing = "uwb.rejected.relocalizing",
    UwbRejectedSensorOff = "uwb.rejected.sensor_off",
    UwbRejectedUnavailable = "uwb.rejected.unavailable",
    UwbUsed = "uwb.used",
}

/// An own sensor stream, as its measurements are counted.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Sensed {
    Odometry,
    Uwb,
    Detection,
    Landmark,
}

/// Why an own measurement was not used, in any stream.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Why {
    /// Older than one already taken.
    OutOfOrder,
    /// A camera frame between keyframes.
    BetweenKeyframes,
    /// Its keyframe had left the window.
    Late,
    /// The role is disabled in the configuration.
    Disabled,
    /// A `sensor_off` fault.
    SensorOff,
    /// After the last keyframe.
    AfterLastKeyframe,
    /// The robot's node was down.
    NodeDown,
    /// The robot was relocalising.
    Relocalizing,
}

impl Outcome {
    /// `<stream>.input`.
    pub fn input(s: Sensed) -> Outcome {
        match s {
            Sensed::Odometry => Outcome::OdometryInput,
            Sensed::Uwb => Outcome::UwbInput,
            Sensed::Detection => Outcome::DetectionInput,
            Sensed::Landmark => Outcome::LandmarkInput,
        }
    }

    /// `<stream>.rejected.<why>`: `Outcome::<Stream>Rejected<Why>`, for every stream and
    /// every [`Why`].
    pub fn rejected(s: Sensed, why: Why) -> Outcome {
        macro_rules! by_stream {
            ($($stream:ident),*; $whys:tt) => {
                match s {
                    $(Sensed::$stream => by_why!($stream $whys),)*
                }
            };
        }
        macro_rules! by_why {
            ($stream:ident [$($why:ident),*]) => {
                paste::paste! {
                    match why {
                        $(Why::$why => Outcome::[<$stream Rejected $why>],)*
                    }
                }
            };
        }
        by_stream!(
            Odometry, Uwb, Detection, Landmark;
            [OutOfOrder, BetweenKeyframes, Late, Disabled, SensorOff,
             AfterLastKeyframe, NodeDown, Relocalizing]
        )
    }
}

/// Measurements by outcome (`uwb.used`, `detection.rejected.late`, ...).
#[derive(Clone, Debug, Default, PartialEq, Serialize, serde::Deserialize)]
pub struct Counts(pub BTreeMap<String, usize>);

impl Counts {
    pub fn add(&mut self, what: Outcome, n: usize) {
        self.add_name(what.name(), n);
    }

    fn add_name(&mut self, what: &str, n: usize) {
        if n == 0 {
            return;
        }
        match self.0.get_mut(what) {
            Some(v) => *v += n,
            None => {
                self.0.insert(what.to_string(), n);
            }
        }
    }

    /// The count under an outcome's name (`"uwb.used"`).
    pub fn get(&self, what: &str) -> usize {
        self.0.get(what).copied().unwrap_or(0)
    }

    pub fn merge(&mut self, o: &Counts) {
        for (k, v) in &o.0 {
            self.add_name(k, *v);
        }
    }

    /// Sum over the outcomes under `prefix.` (not `prefix.input`).
    pub fn outcomes(&self, prefix: &str) -> usize {
        self.0
            .iter()
            .filter(|(k, _)| {
                k.strip_prefix(prefix)
                    .is_some_and(|r| r.starts_with('.') && r != ".input")
            })
            .map(|(_, v)| v)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::Outcome;

    #[test]
    fn every_outcome_has_its_own_name_under_a_stream() {
        let mut names: Vec<&str> = Outcome::ALL.iter().map(|o| o.name()).collect();
        assert!(names.iter().all(|n| n.split('.').count() >= 2), "{names:?}");
        names.sort_unstable();
        let n = names.len();
        names.dedup();
        assert_eq!(names.len(), n, "an outcome name twice");
    }
}

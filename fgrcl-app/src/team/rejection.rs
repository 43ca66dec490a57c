//! What a rejected team or sensor message is counted as.

use super::message::MessageError;
use crate::estimator::Outcome;

impl MessageError {
    /// The count key, `message.rejected.<reason>`.
    pub fn reason(&self) -> &'static str {
        self.outcome().name()
    }

    /// The outcome a rejected team message is counted as.
    pub fn outcome(&self) -> Outcome {
        match self {
            MessageError::TooLarge(_) => Outcome::MessageRejectedTooLarge,
            MessageError::Schema { .. } => Outcome::MessageRejectedSchema,
            MessageError::Decode(_) => Outcome::MessageRejectedMalformed,
            MessageError::Team { .. } => Outcome::MessageRejectedOtherTeam,
            MessageError::Roster { .. } => Outcome::MessageRejectedNotInRoster,
            MessageError::Own => Outcome::MessageRejectedOwn,
            MessageError::Kind { .. } => Outcome::MessageRejectedDetectionKind,
            MessageError::NonFinite(_) => Outcome::MessageRejectedNonFinite,
            MessageError::Inconsistent(_) => Outcome::MessageRejectedInconsistent,
        }
    }

    /// The outcome a rejected sensor message is counted as (`sensor.rejected.<why>`).
    pub fn sensor_outcome(&self) -> Outcome {
        match self {
            MessageError::TooLarge(_) => Outcome::SensorRejectedTooLarge,
            MessageError::Schema { .. } => Outcome::SensorRejectedSchema,
            MessageError::Decode(_) => Outcome::SensorRejectedMalformed,
            MessageError::Team { .. } => Outcome::SensorRejectedOtherTeam,
            MessageError::Roster { .. } => Outcome::SensorRejectedNotInRoster,
            MessageError::Own => Outcome::SensorRejectedOwn,
            MessageError::Kind { .. } => Outcome::SensorRejectedDetectionKind,
            MessageError::NonFinite(_) => Outcome::SensorRejectedNonFinite,
            MessageError::Inconsistent(_) => Outcome::SensorRejectedInconsistent,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::MessageError;

    #[test]
    fn a_sensor_rejection_is_the_team_rejection_under_sensor() {
        for e in [
            MessageError::TooLarge(9),
            MessageError::Own,
            MessageError::NonFinite("range"),
            MessageError::Inconsistent("x".into()),
        ] {
            let (team, sensor) = (e.outcome().name(), e.sensor_outcome().name());
            assert!(team.starts_with("message.rejected."), "{team}");
            assert_eq!(sensor, team.replacen("message.", "sensor.", 1));
        }
    }
}

//! What a rejected team or sensor message is counted as.

use super::message::MessageError;
use crate::counts::Outcome;

impl MessageError {
    /// The count key, `message.rejected.<reason>`.
    pub fn reason(&self) -> &'static str {
        self.outcome().name()
    }

    /// The outcome a rejected team message is counted as.
    pub fn outcome(&self) -> Outcome {
        self.outcomes().0
    }

    /// The outcome a rejected sensor message is counted as (`sensor.rejected.<why>`).
    pub fn sensor_outcome(&self) -> Outcome {
        self.outcomes().1
    }

    /// As a team message and as a sensor message.
    fn outcomes(&self) -> (Outcome, Outcome) {
        use Outcome as O;
        match self {
            MessageError::TooLarge(_) => (O::MessageRejectedTooLarge, O::SensorRejectedTooLarge),
            MessageError::Schema { .. } => (O::MessageRejectedSchema, O::SensorRejectedSchema),
            MessageError::Decode(_) => (O::MessageRejectedMalformed, O::SensorRejectedMalformed),
            MessageError::Team { .. } => (O::MessageRejectedOtherTeam, O::SensorRejectedOtherTeam),
            MessageError::Roster { .. } => {
                (O::MessageRejectedNotInRoster, O::SensorRejectedNotInRoster)
            }
            MessageError::Own => (O::MessageRejectedOwn, O::SensorRejectedOwn),
            MessageError::Kind { .. } => (
                O::MessageRejectedDetectionKind,
                O::SensorRejectedDetectionKind,
            ),
            MessageError::NonFinite(_) => (O::MessageRejectedNonFinite, O::SensorRejectedNonFinite),
            MessageError::Inconsistent(_) => (
                O::MessageRejectedInconsistent,
                O::SensorRejectedInconsistent,
            ),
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

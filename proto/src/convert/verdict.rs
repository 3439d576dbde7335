//! `ReportReply`'s verdicts <-> [`Verdict`]s.

use crate::v1 as pb;
use elites_common::task::Verdict;

/// The reply to a report: one verdict per result, in order, and the reasons of the
/// rejected ones, in order.
pub fn verdicts_to_proto(verdicts: Vec<Verdict>) -> pb::ReportReply {
    let mut rejections = Vec::new();
    let verdicts = verdicts
        .into_iter()
        .map(|v| match v {
            Verdict::Accepted => pb::ResultVerdict::Accepted as i32,
            Verdict::Stale => pb::ResultVerdict::Stale as i32,
            Verdict::Rejected(why) => {
                rejections.push(why);
                pb::ResultVerdict::Rejected as i32
            }
        })
        .collect();
    pb::ReportReply {
        verdicts,
        rejections,
    }
}

/// The verdicts of a report reply. A value this build does not know counts as stale (not
/// taken, not the worker's fault); a rejection without its reason says so.
pub fn verdicts_from_proto(reply: pb::ReportReply) -> Vec<Verdict> {
    let mut reasons = reply.rejections.into_iter();
    reply
        .verdicts
        .into_iter()
        .map(|v| match pb::ResultVerdict::try_from(v) {
            Ok(pb::ResultVerdict::Accepted) => Verdict::Accepted,
            Ok(pb::ResultVerdict::Rejected) => Verdict::Rejected(
                reasons
                    .next()
                    .unwrap_or_else(|| "rejected (no reason given)".into()),
            ),
            _ => Verdict::Stale,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdicts_round_trip_with_their_reasons_in_order() {
        let sent = vec![
            Verdict::Rejected("first".into()),
            Verdict::Accepted,
            Verdict::Stale,
            Verdict::Rejected("second".into()),
        ];
        assert_eq!(verdicts_from_proto(verdicts_to_proto(sent.clone())), sent);
    }

    #[test]
    fn unknown_values_are_stale_and_missing_reasons_are_said() {
        let reply = pb::ReportReply {
            verdicts: vec![99, pb::ResultVerdict::Rejected as i32],
            rejections: Vec::new(),
        };
        assert_eq!(
            verdicts_from_proto(reply),
            vec![
                Verdict::Stale,
                Verdict::Rejected("rejected (no reason given)".into())
            ]
        );
    }
}

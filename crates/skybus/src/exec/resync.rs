//! A restarted lane catching up with its siblings, release by release, until its state is
//! theirs.
//!
//! Replicated lanes are deterministic: fed the same inputs from the same state they compute the
//! same bytes. A restarted lane therefore takes a sibling's checkpoint of the release just before
//! its own, and from then on compares, before every release, its own checkpoint of the release
//! before with the sibling's. Equal once: the lane is in step, and stays so by determinism.
//! Different (its first release read an input its sibling did not see, or held where the
//! sibling flew): it takes the sibling's state again. One exact restore is not enough on a noisy
//! box; the comparison is what makes the rejoin certain.
//!
//! With two siblings (three lanes), their checkpoints must agree to be taken: a lane never copies
//! a state that has no majority. Buffers are allocated when the lane starts, not at releases.

use crate::status::{CheckpointPage, CHECKPOINT_BYTES};

/// Releases a restarted lane keeps trying before it gives up (and stays isolated).
pub const RESYNC_RELEASES: u32 = 200;

/// How a restarted lane's resync went, for the report.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ResyncOutcome {
    /// Times it took a sibling's state.
    pub restores: u32,
    /// Logical time of the release after which its own state equalled its sibling's.
    pub agreed_at_ns: Option<u64>,
    /// Releases at which two siblings' checkpoints disagreed (nothing was taken).
    pub no_majority: u32,
}

/// A restarted lane's resync in progress.
pub struct Resync {
    siblings: Vec<&'static CheckpointPage>,
    own: Option<&'static CheckpointPage>,
    mine: Box<[u8]>,
    theirs: [Box<[u8]>; 2],
    tries: u32,
    outcome: ResyncOutcome,
}

impl Resync {
    /// `siblings`: the other lanes' checkpoint pages (at most two are consulted); `own`: this
    /// lane's, which it writes after every release.
    pub fn new(siblings: &[&'static CheckpointPage], own: Option<&'static CheckpointPage>) -> Self {
        let buf = || vec![0u8; CHECKPOINT_BYTES].into_boxed_slice();
        Self {
            siblings: siblings.iter().copied().take(2).collect(),
            own,
            mine: buf(),
            theirs: [buf(), buf()],
            tries: 0,
            outcome: ResyncOutcome::default(),
        }
    }

    /// Before the release that follows the one at `before`: the siblings' state after `before`
    /// if this lane should take it, `None` if it is already in step or nothing can be taken.
    /// No allocation.
    pub fn before_release(&mut self, before: u64) -> Option<&[u8]> {
        let first = self.tries == 0;
        self.tries += 1;
        let n0 = self.siblings.first()?.at_into(before, &mut self.theirs[0]);
        let n1 = self
            .siblings
            .get(1)
            .and_then(|p| p.at_into(before, &mut self.theirs[1]));
        let (reference, n) = match (n0, n1) {
            (Some(a), Some(b)) if self.theirs[0][..a] != self.theirs[1][..b] => {
                self.outcome.no_majority += 1;
                return None;
            }
            (Some(a), _) => (0, a),
            (None, Some(b)) => (1, b),
            (None, None) => return None,
        };
        // At its first release the lane's state is whatever it restored from its own page (or
        // nothing), not necessarily that page's entry at `before`: take the sibling's.
        if !first {
            if let Some(m) = self.own.and_then(|p| p.at_into(before, &mut self.mine)) {
                if self.mine[..m] == self.theirs[reference][..n] {
                    self.outcome.agreed_at_ns = Some(before);
                    return None;
                }
            }
        }
        self.outcome.restores += 1;
        Some(&self.theirs[reference][..n])
    }

    /// In step, or out of releases to try.
    pub fn finished(&self) -> bool {
        self.outcome.agreed_at_ns.is_some() || self.tries >= RESYNC_RELEASES
    }

    /// What the resynchronisation did so far.
    pub fn outcome(&self) -> ResyncOutcome {
        self.outcome
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::Ordering;

    fn page() -> &'static CheckpointPage {
        // A zeroed page, as the launcher creates it.
        let p: Box<CheckpointPage> = unsafe { Box::new(std::mem::zeroed()) };
        p.magic.store(crate::status::MAGIC, Ordering::Relaxed);
        Box::leak(p)
    }

    #[test]
    fn takes_the_sibling_until_its_own_state_is_equal() {
        let (sib, own) = (page(), page());
        let mut r = Resync::new(&[sib], Some(own));
        sib.write(100, &[1, 2, 3]);
        // First release: taken, whatever the own page says.
        own.write(100, &[1, 2, 3]);
        assert_eq!(r.before_release(100), Some(&[1u8, 2, 3][..]));
        // Its release 200 went differently (it read another input): taken again.
        sib.write(200, &[4, 5, 6]);
        own.write(200, &[4, 5, 7]);
        assert_eq!(r.before_release(200), Some(&[4u8, 5, 6][..]));
        assert!(!r.finished());
        // Now equal: in step, nothing taken.
        sib.write(300, &[7]);
        own.write(300, &[7]);
        assert_eq!(r.before_release(300), None);
        assert!(r.finished());
        assert_eq!(
            r.outcome(),
            ResyncOutcome {
                restores: 2,
                agreed_at_ns: Some(300),
                no_majority: 0
            }
        );
    }

    #[test]
    fn two_siblings_must_agree_and_a_missing_checkpoint_is_waited_for() {
        let (a, b, own) = (page(), page(), page());
        let mut r = Resync::new(&[a, b], Some(own));
        // Neither sibling has the release: nothing taken, try again.
        assert_eq!(r.before_release(100), None);
        a.write(200, &[1]);
        b.write(200, &[2]);
        assert_eq!(r.before_release(200), None);
        assert_eq!(r.outcome().no_majority, 1);
        a.write(300, &[3]);
        b.write(300, &[3]);
        assert_eq!(r.before_release(300), Some(&[3u8][..]));
        // Only one sibling left (the other died): it is taken alone.
        a.write(400, &[4]);
        assert_eq!(r.before_release(400), Some(&[4u8][..]));
        assert!(!r.finished());
    }

    #[test]
    fn gives_up_after_its_releases() {
        let (a, own) = (page(), page());
        let mut r = Resync::new(&[a], Some(own));
        for k in 0..RESYNC_RELEASES as u64 {
            a.write(k, &[1]);
            own.write(k, &[2]);
            assert!(!r.finished());
            assert!(r.before_release(k).is_some());
        }
        assert!(r.finished());
        assert_eq!(r.outcome().agreed_at_ns, None);
    }
}

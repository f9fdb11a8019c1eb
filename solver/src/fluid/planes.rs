//! Sharing a sweep over z planes among rayon's threads.
//!
//! The explicit momentum sweep and the Fourier-space solve write each value of their
//! outputs from inputs they only read, so the planes can be computed in any order and on
//! any thread with the same bits. [`for_planes`] cuts a set of mutable arrays into
//! contiguous runs of whole planes, one per task, by recursive `rayon::join` (no heap
//! allocation), and runs the body on each. With one task it runs the body directly, so a
//! serial job never touches rayon's queues.

/// `N` arrays cut to the same run of planes `k0 .. k0 + planes`. An array may be empty (a
/// component the grid does not have, a pressure that is not stored): it stays empty.
pub(crate) struct PlaneSlices<'a, T, const N: usize> {
    /// The arrays, each `planes × plane_len` long (or empty).
    pub arrays: [&'a mut [T]; N],
    /// The first plane of the run.
    pub k0: usize,
    /// How many planes the run holds.
    pub planes: usize,
}

impl<'a, T, const N: usize> PlaneSlices<'a, T, N> {
    /// The run `k0 .. k0 + at` and the rest.
    fn split(self, at: usize, plane_len: usize) -> (Self, Self) {
        let mut left: [&'a mut [T]; N] = std::array::from_fn(|_| <&mut [T]>::default());
        let mut right: [&'a mut [T]; N] = std::array::from_fn(|_| <&mut [T]>::default());
        for (i, a) in self.arrays.into_iter().enumerate() {
            if !a.is_empty() {
                let (l, r) = a.split_at_mut(at * plane_len);
                left[i] = l;
                right[i] = r;
            }
        }
        (
            PlaneSlices {
                arrays: left,
                k0: self.k0,
                planes: at,
            },
            PlaneSlices {
                arrays: right,
                k0: self.k0 + at,
                planes: self.planes - at,
            },
        )
    }
}

/// How many tasks to share `planes` planes into: one per thread of the current pool.
pub(crate) fn tasks_for(planes: usize) -> usize {
    if planes > 1 {
        rayon::current_num_threads().min(planes).max(1)
    } else {
        1
    }
}

/// Runs `body` on `tasks` disjoint runs of whole planes of `slices`.
pub(crate) fn for_planes<T: Send, const N: usize>(
    slices: PlaneSlices<'_, T, N>,
    plane_len: usize,
    tasks: usize,
    body: &(impl Fn(PlaneSlices<'_, T, N>) + Sync),
) {
    if tasks <= 1 || slices.planes <= 1 {
        body(slices);
        return;
    }
    let left_tasks = tasks / 2;
    let at = slices.planes * left_tasks / tasks;
    let (l, r) = slices.split(at.max(1), plane_len);
    rayon::join(
        || for_planes(l, plane_len, left_tasks, body),
        || for_planes(r, plane_len, tasks - left_tasks, body),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_plane_is_visited_once_for_any_task_count() {
        for tasks in 1..6 {
            let (planes, len) = (7, 3);
            let mut a = vec![0usize; planes * len];
            let mut b: Vec<usize> = Vec::new();
            let s = PlaneSlices {
                arrays: [&mut a[..], &mut b[..]],
                k0: 0,
                planes,
            };
            for_planes(s, len, tasks, &|p: PlaneSlices<'_, usize, 2>| {
                assert!(p.arrays[1].is_empty());
                for (i, v) in p.arrays[0].iter_mut().enumerate() {
                    *v += p.k0 * len + i + 1;
                }
            });
            let want: Vec<usize> = (1..=planes * len).collect();
            assert_eq!(a, want, "{tasks} tasks");
        }
    }
}

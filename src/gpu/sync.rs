//! Barriers from declared uses. A pass declares how it uses a resource (the stages, the access, an
//! image's layout); [`UseState`] remembers what the resource saw since its last write, and gives
//! the one barrier a new use needs: after a write (or a layout change), everything before it; a
//! read after reads in the same layout needs none, once the last write is visible to it.

use super::util;
use super::Image;
use ash::vk;

type Stages = vk::PipelineStageFlags2;
type Access = vk::AccessFlags2;

/// Every access that writes.
const WRITES: Access = Access::from_raw(
    Access::SHADER_WRITE.as_raw()
        | Access::SHADER_STORAGE_WRITE.as_raw()
        | Access::COLOR_ATTACHMENT_WRITE.as_raw()
        | Access::DEPTH_STENCIL_ATTACHMENT_WRITE.as_raw()
        | Access::TRANSFER_WRITE.as_raw()
        | Access::HOST_WRITE.as_raw()
        | Access::MEMORY_WRITE.as_raw(),
);

/// How a pass uses a resource.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Use {
    pub stages: Stages,
    pub access: Access,
    /// The image layout the use needs (`UNDEFINED` for a buffer).
    pub layout: vk::ImageLayout,
    /// The use overwrites the whole resource: its old contents need not be kept.
    pub discards: bool,
}

impl Use {
    /// A buffer read or written in `stages` with `access`.
    pub const fn buffer(stages: Stages, access: Access) -> Use {
        Use {
            stages,
            access,
            layout: vk::ImageLayout::UNDEFINED,
            discards: false,
        }
    }

    /// An image used in `stages` with `access`, in `layout`.
    pub const fn image(stages: Stages, access: Access, layout: vk::ImageLayout) -> Use {
        Use {
            stages,
            access,
            layout,
            discards: false,
        }
    }

    /// The same use, overwriting the whole resource.
    pub const fn discarding(self) -> Use {
        Use {
            discards: true,
            ..self
        }
    }

    const fn writes(&self) -> bool {
        self.access.as_raw() & WRITES.as_raw() != 0
    }
}

/// What a resource saw since its last write: where (and how) it was written, what has already
/// been made visible of that write, what read it since, its layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UseState {
    write: (Stages, Access),
    visible: (Stages, Access),
    reads: Stages,
    layout: vk::ImageLayout,
}

impl Default for UseState {
    /// A resource nothing used yet (an image in `UNDEFINED`).
    fn default() -> UseState {
        UseState {
            write: (Stages::NONE, Access::NONE),
            visible: (Stages::NONE, Access::NONE),
            reads: Stages::NONE,
            layout: vk::ImageLayout::UNDEFINED,
        }
    }
}

/// One barrier: a global memory barrier for a buffer, an image barrier (with its layout
/// transition) for each image of an image resource.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Barrier {
    pub src: (Stages, Access),
    pub dst: (Stages, Access),
    pub old: vk::ImageLayout,
    pub new: vk::ImageLayout,
}

impl UseState {
    /// The barrier `next` needs after what the resource saw so far (`None`: it needs none), and
    /// the state after it.
    pub fn then(&mut self, next: Use) -> Option<Barrier> {
        let dst = (next.stages, next.access);
        if next.writes() || next.layout != self.layout {
            // Write after write (and after a layout change), write after read: everything
            // before it in the stages it ran in, the last write made available.
            let barrier = Barrier {
                src: (self.write.0 | self.reads, self.write.1),
                dst,
                old: if next.discards {
                    vk::ImageLayout::UNDEFINED
                } else {
                    self.layout
                },
                new: next.layout,
            };
            *self = UseState {
                write: (
                    next.stages,
                    Access::from_raw(next.access.as_raw() & WRITES.as_raw()),
                ),
                visible: dst,
                reads: if next.writes() {
                    Stages::NONE
                } else {
                    next.stages
                },
                layout: next.layout,
            };
            return Some(barrier);
        }
        self.reads |= next.stages;
        let seen = self.visible.0.contains(next.stages) && self.visible.1.contains(next.access);
        if seen || self.write.0 == Stages::NONE {
            return None;
        }
        self.visible = (self.visible.0 | next.stages, self.visible.1 | next.access);
        Some(Barrier {
            src: self.write,
            dst,
            old: self.layout,
            new: self.layout,
        })
    }
}

impl Barrier {
    /// Records the barrier: on each of `images`, or as a global memory barrier when there are
    /// none (a buffer).
    pub fn record(&self, dev: &ash::Device, cmd: vk::CommandBuffer, images: &[&Image]) {
        if images.is_empty() {
            util::memory_barrier(dev, cmd, self.src, self.dst);
        }
        for image in images {
            util::image_barrier(dev, cmd, image, self.src, self.dst, self.old, self.new);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const WRITE: Use = Use::buffer(Stages::COMPUTE_SHADER, Access::SHADER_STORAGE_WRITE);
    const READ_CS: Use = Use::buffer(Stages::COMPUTE_SHADER, Access::SHADER_STORAGE_READ);
    const READ_FS: Use = Use::buffer(Stages::FRAGMENT_SHADER, Access::SHADER_STORAGE_READ);

    #[test]
    fn reads_after_a_write_wait_for_it_once_each() {
        let mut s = UseState::default();
        let first = s
            .then(WRITE)
            .expect("a first write waits for nothing but has a barrier");
        assert_eq!(first.src, (Stages::NONE, Access::NONE));
        let b = s.then(READ_CS).expect("a read after a write");
        assert_eq!(
            b.src,
            (Stages::COMPUTE_SHADER, Access::SHADER_STORAGE_WRITE)
        );
        assert_eq!(b.dst, (Stages::COMPUTE_SHADER, Access::SHADER_STORAGE_READ));
        assert_eq!(
            s.then(READ_CS),
            None,
            "the same read again: already visible"
        );
        let b = s.then(READ_FS).expect("a read in another stage");
        assert_eq!(b.dst.0, Stages::FRAGMENT_SHADER);
        // A write after those reads waits for them (and for the last write).
        let b = s.then(WRITE).expect("a write after reads");
        assert_eq!(
            b.src.0,
            Stages::COMPUTE_SHADER | Stages::FRAGMENT_SHADER,
            "write after read waits for every reader"
        );
    }

    #[test]
    fn a_layout_change_is_a_barrier_and_a_discarding_write_drops_the_contents() {
        let attach = Use::image(
            Stages::COLOR_ATTACHMENT_OUTPUT,
            Access::COLOR_ATTACHMENT_WRITE,
            vk::ImageLayout::COLOR_ATTACHMENT_OPTIMAL,
        )
        .discarding();
        let read = Use::image(
            Stages::COMPUTE_SHADER,
            Access::SHADER_STORAGE_READ,
            vk::ImageLayout::GENERAL,
        );
        let mut s = UseState::default();
        let b = s.then(attach).unwrap();
        assert_eq!((b.old, b.new), (vk::ImageLayout::UNDEFINED, attach.layout));
        let b = s.then(read).unwrap();
        assert_eq!((b.old, b.new), (attach.layout, vk::ImageLayout::GENERAL));
        assert_eq!(
            b.src,
            (
                Stages::COLOR_ATTACHMENT_OUTPUT,
                Access::COLOR_ATTACHMENT_WRITE
            )
        );
        assert_eq!(s.then(read), None);
        // The next frame's discarding write: from UNDEFINED, after the reads.
        let b = s.then(attach).unwrap();
        assert_eq!(b.old, vk::ImageLayout::UNDEFINED);
        assert!(b.src.0.contains(Stages::COMPUTE_SHADER));
    }
}

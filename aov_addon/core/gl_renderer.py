"""What every renderer of core holds on its GL context (camera pass, gather, UV rasterizer).

bpy cannot be imported here. A pass makes its textures and framebuffers, and releases them in a
``finally`` through ``release``, so that a cancelled pass (its generator closed) leaves nothing
behind.
"""
from __future__ import annotations

from .gl_context import create_context, renderer_string
from .kernel_program import edge_table_texture


class GLRenderer:
    """One GL context (made here if none is given), the union rule's edge table made once, and a
    framebuffer that outlives every pass."""

    def __init__(self, ctx=None):
        self.ctx = ctx or create_context()
        self._edge_table = None
        # bound before a pass's own framebuffers are released, as moderngl rebinds the last used
        # framebuffer and a deleted one is a GL error
        self._idle_fbo = self.ctx.framebuffer(color_attachments=[self.ctx.renderbuffer((1, 1))])

    @property
    def renderer(self) -> str:
        return renderer_string(self.ctx)

    @property
    def idle_framebuffer(self):
        """The 1×1 framebuffer bound while no pass draws (and before a pass's own are released)."""
        return self._idle_fbo

    def edge_table(self):
        """The union rule's edge table texture (``kernel_program.edge_table_texture``)."""
        if self._edge_table is None:
            self._edge_table = edge_table_texture(self.ctx)
        return self._edge_table

    def release(self, objects) -> None:
        """Bind the idle framebuffer, then release ``objects`` (GL objects a pass made)."""
        self._idle_fbo.use()
        for obj in objects:
            obj.release()

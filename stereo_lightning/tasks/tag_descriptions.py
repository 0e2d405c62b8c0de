"""Each scalar's unit as its TensorBoard description (the text a reader sees beside a chart).

Lightning's TensorBoard logger writes scalars without one. ``describe_scalars(writer)`` makes
the writer attach ``tag_units.unit_of(tag)`` to the first value of every tag, which is where
TensorBoard reads a tag's description from; the values, steps and files are unchanged.
"""

from __future__ import annotations

from stereo_lightning.tasks.tag_units import unit_of


def describe_scalars(writer) -> None:
    """Wrap ``writer.add_scalar`` (a torch SummaryWriter) once; other writers are left alone."""
    from torch.utils.tensorboard import SummaryWriter
    from torch.utils.tensorboard.summary import scalar

    if not isinstance(writer, SummaryWriter) or getattr(writer, "describes_scalars", False):
        return
    described: set[str] = set()

    def add_scalar(tag, scalar_value, global_step=None, walltime=None, new_style=False,
                   double_precision=False):  # fmt: skip
        summary = scalar(tag, scalar_value, new_style=new_style, double_precision=double_precision)
        unit = None if tag in described else unit_of(tag)
        described.add(tag)
        if unit:
            for value in summary.value:
                value.metadata.summary_description = f"unit: {unit}"
        writer._get_file_writer().add_summary(summary, global_step, walltime)

    writer.add_scalar = add_scalar
    writer.describes_scalars = True

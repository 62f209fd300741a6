"""Running a cell: ``hrc up`` (plan, the run loop, supervision, its progress line and summary), the
payload identification, the embedded router and compose's probe, and the deployment's own checks
(``hrc check``, ``hrc kuka-files``). It may use the tools (hrc/tools) to show what it runs."""

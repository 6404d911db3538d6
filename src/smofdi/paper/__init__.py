"""The paper reproduction: study, figures, audit, report."""

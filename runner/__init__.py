"""fmuloop runner: diagram schema and loader, scheduler, master algorithm, results, CLI."""

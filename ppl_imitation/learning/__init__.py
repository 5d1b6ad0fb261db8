"""The learning wing: the domains, planners, agents and the vectorised harness in which the
closed-form posterior drives the agents (docs/domains.md, docs/agents.md, docs/protocol.md).
It imports `ppl_imitation.inference`, never `ppl_imitation.study`."""

# core/planning

# core/features

# core/gcs

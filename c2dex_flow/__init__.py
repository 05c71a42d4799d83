"""C2Dex: contact-consistent reconstruction and retargeting, as a content-hashed DAG."""
